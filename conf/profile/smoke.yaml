# @package _global_
# Smoke profile: the whole pipeline in minutes (`make smoke`; the tests use it too).
rounds: 1

collect_demo:
  episodes_per_task: 2
