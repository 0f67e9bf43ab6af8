# PAVE pipeline parameters: the source of truth for params.yaml. One section per stage (DVC tracks
# each stage's sections; see dvc.yaml). `dvc exp run -S key=value` composes params.yaml from this
# file through Hydra; after editing it by hand, run `pave-stage params` to regenerate params.yaml.
# Validated by pave_core/config.py: unknown keys, wrong types and out-of-range values stop a stage.

defaults:
  - _self_
  - profile: null   # `profile=smoke` selects conf/profile/smoke.yaml

# Evolution rounds after the base actor (paper: 3).
rounds: 3
# Derived from `rounds` (do not edit): one entry per round, naming the round it follows. dvc.yaml's
# per-round stages iterate over it, so raising `rounds` adds stages and lowering it removes them.
round_ids: ${pave_rounds:${rounds}}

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
