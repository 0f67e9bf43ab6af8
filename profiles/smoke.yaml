# Smoke profile: the whole pipeline in minutes (`make smoke`; the tests use it too).
rounds: 1

sim:
  tasks: [Lift, Stack, PickPlaceCan]
  image_size: 64
  horizon: {}

collect_demo:
  episodes_per_task: 2
  workers: 2
