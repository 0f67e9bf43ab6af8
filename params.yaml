# PAVE pipeline parameters: one section per stage (DVC tracks each stage's sections; see dvc.yaml).
# Validated by pave_core/config.py: unknown keys, wrong types and out-of-range values stop a stage.

# Evolution rounds after the base actor (paper: 3). Read by the final report stage only.
rounds: 3

sim:
  # robosuite Panda tasks the whole loop runs on.
  tasks: [Lift, Stack, PickPlaceCan]
  # Square resolution of both cameras (global `agentview`, wrist `robot0_eye_in_hand`).
  image_size: 64
  # Optional per-task override of M_task (max steps; also C_fail). Defaults: pave_core/sim/tasks.py.
  horizon: {}

collect_demo:
  # Scripted expert demonstrations per task (the `demo` split).
  episodes_per_task: 100
  # Simulator worker processes; episodes are byte-identical whatever this is.
  workers: 2
