# The PAVE loop as DVC stages. Each stage is one `pave-stage` command; its deps name the code it
# runs and its params the params.yaml sections it reads (the same sections its config hash covers,
# checked by tests/test_dvc_pipeline.py).
stages:
  collect_demo:
    cmd: pave-stage collect --round 0
    deps:
      - stages/collect.py
      - stages/common.py
      - pave_core/collect.py
      - pave_core/artifacts.py
      - pave_core/config.py
      - pave_core/episodes
      - pave_core/sim
    params:
      - sim
      - collect_demo
    outs:
      - data/demo
