# @package _global_
# The known-answer regime (docs/experiments.md, "Choices that decide the return"): Lift, with
# demonstrations of three scripted strategies from the same states (pave_core/sim/experts.py):
# direct (fast, reliable), detour (succeeds, about twice as long) and hasty (skips the alignment,
# fails on about half the states). Every evaluation and rollout episode is classified by the
# strategy it followed (pave_core/sim/behaviour.py), so the right answer is known beforehand: under
# "positive" a round's actor should go direct. The paper's loop otherwise: reward -1 per step,
# N = H = 20, top 30% positive, label dropout 0.3, demonstrations positive.
# `scripts/workspace.sh choices data/choices`, or as experiments (`ablations.py --profile choices`).
rounds: 1

sim:
  tasks: [Lift]
  # Room for a policy's detour (the expert's takes 62-71 steps, the direct 31-39): a detour that
  # succeeds late is the slow success it is meant to be, not a failure.
  horizon: {Lift: 120}

collect_demo:
  # 50 states, each shown with every strategy (150 episodes; about 125 succeed, and only those train)
  episodes_per_task: 50
  strategies: [direct, detour, hasty]

actor:
  steps: 4000
  curriculum_tasks: []
  curriculum_steps: 0

evolve:
  steps: 4000

collect_rollouts:
  # the paper's 96 rollouts a round, here all on Lift
  episodes_per_task: 96
  # 8 of each chunk's 20 actions, then a new chunk: executing all 20 closed the imitator's direct
  # grasp open-loop from a view taken 10 cm above the cube, so the direct approach, the known answer,
  # was the less reliable one and the detour had the best return in the rollouts; on dev, seed 0's
  # base actor went direct at 53.7% success with 20 steps a chunk, 87.5% with 8 (docs/experiments.md)
  execute_steps: 8

critic:
  # ~6,000 pooled states in round 1: 1,000 updates of 64 are ~10 passes (the evolve regime's size)
  steps: 1000

evaluate:
  # three times the default's states: the goals need at least 150 episodes per seed and arm
  episodes_per_task: 150
  execute_steps: 8  # as the rollouts (above)

conditions:
  episodes_per_task: 150

robustness:
  dimensions: []
