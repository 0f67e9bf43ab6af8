# @package _global_
# Lift only: demonstrations, base actor and three evolution rounds in well under an hour on a
# 2-core CPU (`make lift`, workspace data/lift). Same code and defaults as the main job otherwise.
sim:
  tasks: [Lift]

actor:
  steps: 4000
  # one task: nothing to put first
  curriculum_tasks: []
  curriculum_steps: 0

evolve:
  steps: 4000

collect_rollouts:
  episodes_per_task: 24
