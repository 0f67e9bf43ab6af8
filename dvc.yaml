# The PAVE loop as DVC stages. Each stage is one `pave-stage` command; its deps name the code it
# runs (every pave_core/stages module it imports; checked by tests/test_dvc_pipeline.py) and its
# params the params.yaml sections it reads, which are exactly what its config hash covers.
# Per-round stages (collect@r -> encode@r -> critic@r -> advantages@r -> relabel@r -> actor@r ->
# evaluate@r) will iterate `foreach: ${round_ids}` and name `data/r${item.prev}/...` as deps.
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

  encode_demo:
    cmd: pave-stage encode --round 0
    deps:
      - data/demo
      - stages/encode.py
      - stages/common.py
      - pave_core/features.py
      - pave_core/targets.py
      - pave_core/models
      - pave_core/sim/tasks.py
      - pave_core/artifacts.py
      - pave_core/config.py
      - pave_core/episodes
    params:
      - model
      - targets
      - encode
    outs:
      - data/r0/features

  base_actor:
    cmd: pave-stage actor --round 0
    deps:
      - data/r0/features
      - stages/actor.py
      - stages/common.py
      - pave_core/train
      - pave_core/normalizer.py
      - pave_core/features.py
      - pave_core/targets.py
      - pave_core/models
      - pave_core/sim/tasks.py
      - pave_core/artifacts.py
      - pave_core/config.py
      - pave_core/episodes
    params:
      - model
      - actor
    outs:
      - data/r0/actor

  evaluate_base:
    cmd: pave-stage evaluate --round 0
    deps:
      - data/r0/actor
      - stages/evaluate.py
      - stages/common.py
      - pave_core/evaluation.py
      - pave_core/policy.py
      - pave_core/normalizer.py
      - pave_core/collect.py
      - pave_core/models
      - pave_core/sim
      - pave_core/artifacts.py
      - pave_core/config.py
      - pave_core/episodes
    params:
      - sim
      - evaluate
    outs:
      - data/r0/eval
    metrics:
      - data/r0/metrics.json:
          cache: false
