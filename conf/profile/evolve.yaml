# @package _global_
# Where value-guided evolution has something to select (issue: labels that carry signal): Lift
# only, with a base actor that succeeds on part of the fresh states, so every round's rollouts mix
# successes and failures; 48 rollouts per round to rank; each round's actor also tested under
# positive, null and negative on all 50 evaluation states. How it was chosen (on dev): README.
sim:
  tasks: [Lift]

collect_demo:
  episodes_per_task: 25

actor:
  steps: 4000
  curriculum_tasks: []
  curriculum_steps: 0

evolve:
  steps: 4000

collect_rollouts:
  episodes_per_task: 48

conditions:
  episodes_per_task: 50

robustness:
  dimensions: []
