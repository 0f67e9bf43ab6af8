# @package _global_
# Smoke profile: the whole loop (demos, base actor, one round, evaluation) in minutes, to check the
# machinery rather than the numbers (`make smoke`; the tests use it too).
rounds: 1

sim:
  # Long enough for the scripted experts (longest of 50 demos: Lift 39, Stack 84, PickPlaceCan 213
  # steps), short enough that the untrained smoke actors fail fast.
  horizon: {Lift: 60, Stack: 100, PickPlaceCan: 220}

# A handful of short episodes per stage: simulator workers in the stage's own process (a pool of
# two would cost more to start than its episodes take).
collect_demo:
  episodes_per_task: 2
  workers: 1

actor:
  steps: 40
  curriculum_tasks: [Lift]
  curriculum_steps: 10
  warmup_steps: 5
  log_every: 10

evolve:
  steps: 40

evaluate:
  episodes_per_task: 1
  gifs_per_task: 1
  workers: 1

robustness:
  episodes_per_task: 1
  dimensions: [camera, sensor_noise]

report:
  latency_calls: 5

collect_rollouts:
  episodes_per_task: 2
  workers: 1

critic:
  steps: 40
  # 6 rollouts: two folds of three episodes
  cross_fit_folds: 2
  workers: 1

conditions:
  episodes_per_task: 1
