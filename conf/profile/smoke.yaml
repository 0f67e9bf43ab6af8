# @package _global_
# Smoke profile: the whole loop (demos, base actor, one round, evaluation) in minutes, to check the
# machinery rather than the numbers (`make smoke`; the tests use it too).
rounds: 1

collect_demo:
  episodes_per_task: 2

actor:
  steps: 40
  warmup_steps: 5
  log_every: 10

evaluate:
  episodes_per_task: 1

collect_rollouts:
  episodes_per_task: 2

critic:
  steps: 40
