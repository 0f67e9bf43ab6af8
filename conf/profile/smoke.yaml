# @package _global_
# Smoke profile: the whole loop (demos, base actor, one round, evaluation) in minutes, to check the
# machinery rather than the numbers (`make smoke`; the tests use it too).
rounds: 1

sim:
  # Two tasks (task balance, the curriculum and per-task labels still have something to do) whose
  # episodes are short; PickPlaceCan's cost several times a Lift episode's.
  tasks: [Lift, Stack]
  # Long enough for the scripted experts on the smoke's demo states (Lift 34, Stack 77 steps),
  # short enough that the untrained smoke actors fail fast.
  horizon: {Lift: 50, Stack: 90}

# A handful of short episodes per stage: simulator workers in the stage's own process (a pool of
# two would cost more to start than its episodes take).
collect_demo:
  episodes_per_task: 1
  workers: 1

# Enough updates and rows to exercise every loss, the curriculum and the schedule; what a smoke
# actor learns does not matter.
actor:
  steps: 20
  batch_size: 16
  curriculum_tasks: [Lift]
  curriculum_steps: 5
  warmup_steps: 2
  log_every: 5

evolve:
  steps: 20

evaluate:
  episodes_per_task: 1
  gifs_per_task: 1
  workers: 1

robustness:
  episodes_per_task: 1
  dimensions: [camera]

report:
  latency_calls: 5

collect_rollouts:
  episodes_per_task: 1
  workers: 1

critic:
  steps: 10
  batch_size: 32
  # 3 rollouts per round: two folds
  cross_fit_folds: 2
  workers: 1

conditions:
  episodes_per_task: 1
