# The PAVE loop as DVC stages. Each stage is one `pave-stage` command, run as `python -m stages.cli`
# so that it imports the code of the workspace it runs in: a queued experiment's temp copy runs the
# code it was queued with (the `pave-stage` entry point imports the editable install's checkout,
# whatever it holds by then). Its deps name the code it runs (every pave_core/stages module it
# imports; checked by tests/test_dvc_pipeline.py) and its params the params.yaml sections it reads,
# which are exactly what its config hash covers.
# Rounds: the per-round stages collect@r -> encode@r -> pool@r -> critic@r -> advantages@r ->
# relabel@r -> actor@r -> evaluate@r iterate `foreach: ${round_ids}` (one entry per round, expanded
# from `rounds` by hydra_plugins/pave_rounds) and name round r-1 through `${item.prev}`, so raising
# `rounds` adds stages without touching earlier rounds. No per-round stage reads `rounds` itself.
stages:
  collect_demo:
    cmd: python -m stages.cli collect --round 0
    deps:
      - stages/collect.py
      - stages/common.py
      - pave_core/collect.py
      - pave_core/ray_backend.py
      - pave_core/artifacts.py
      - pave_core/config.py
      - pave_core/runtime.py
      - pave_core/distributed.py
      - pave_core/episodes
      - pave_core/sim
    params:
      - sim
      - collect_demo
      - cluster
    outs:
      - data/demo

  # The frozen encoder, prepared once: a seeded random init, a local folder, or the weights a
  # package ships (model.encoder_weights), with their source (package, version, sha256) recorded.
  weights:
    cmd: python -m stages.cli weights
    deps:
      - stages/weights.py
      - stages/common.py
      - pave_core/weights.py
      - pave_core/features.py
      - pave_core/targets.py
      - pave_core/models
      - pave_core/sim/tasks.py
      - pave_core/sim/libero_table.py
      - pave_core/artifacts.py
      - pave_core/config.py
      - pave_core/episodes
      - pave_core/runtime.py
      - pave_core/distributed.py
    params:
      - model
      - sim.image_size
    outs:
      - data/r0/weights

  encode_demo:
    cmd: python -m stages.cli encode --round 0
    deps:
      - data/demo
      - data/r0/weights
      - stages/encode.py
      - stages/common.py
      - pave_core/features.py
      - pave_core/targets.py
      - pave_core/models
      - pave_core/sim/tasks.py
      - pave_core/sim/libero_table.py
      - pave_core/artifacts.py
      - pave_core/config.py
      - pave_core/runtime.py
      - pave_core/distributed.py
      - pave_core/episodes
    params:
      - model
      - targets
      - encode
      - runtime
    outs:
      - data/r0/features

  base_actor:
    cmd: python -m stages.cli actor --round 0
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
      - pave_core/sim/libero_table.py
      - pave_core/artifacts.py
      - pave_core/config.py
      - pave_core/runtime.py
      - pave_core/distributed.py
      - pave_core/episodes
    params:
      - model
      - sim.image_size
      - actor
      - runtime
    outs:
      - data/r0/actor

  pool_base:
    cmd: python -m stages.cli pool --round 0
    deps:
      - stages/pool.py
      - stages/common.py
      - pave_core/pool.py
      - pave_core/features.py
      - pave_core/targets.py
      - pave_core/models
      - pave_core/sim/tasks.py
      - pave_core/sim/libero_table.py
      - pave_core/artifacts.py
      - pave_core/config.py
      - pave_core/runtime.py
      - pave_core/distributed.py
      - pave_core/episodes
    outs:
      - data/r0/pool

  evaluate_base:
    cmd: python -m stages.cli evaluate --round 0
    deps:
      - data/r0/actor
      - stages/evaluate.py
      - stages/collect.py
      - stages/common.py
      - pave_core/evaluation.py
      - pave_core/media.py
      - pave_core/policy.py
      - pave_core/normalizer.py
      - pave_core/collect.py
      - pave_core/ray_backend.py
      - pave_core/models
      - pave_core/sim
      - pave_core/artifacts.py
      - pave_core/config.py
      - pave_core/runtime.py
      - pave_core/distributed.py
      - pave_core/episodes
    params:
      - sim
      - evaluate
      - runtime
      - cluster
    outs:
      - data/r0/eval
      - data/r0/media
      - data/r0/outcomes.json:
          cache: false
    metrics:
      - data/r0/metrics.json:
          cache: false
    plots:
      - data/r0/success.json:
          cache: false
          x: round
          y: mean

  # The blind control every results table carries (the report's last success row): the base
  # actor's model, data and budget with its visual tokens zeroed, on the same held-out episodes.
  blind_actor:
    cmd: python -m stages.cli actor --round 0 --blind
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
      - pave_core/sim/libero_table.py
      - pave_core/artifacts.py
      - pave_core/config.py
      - pave_core/runtime.py
      - pave_core/distributed.py
      - pave_core/episodes
    params:
      - model
      - sim.image_size
      - actor
      - runtime
    outs:
      - data/blind/actor

  evaluate_blind:
    cmd: python -m stages.cli evaluate --round 0 --blind
    deps:
      - data/blind/actor
      - stages/evaluate.py
      - stages/collect.py
      - stages/common.py
      - pave_core/evaluation.py
      - pave_core/media.py
      - pave_core/policy.py
      - pave_core/normalizer.py
      - pave_core/collect.py
      - pave_core/ray_backend.py
      - pave_core/models
      - pave_core/sim
      - pave_core/artifacts.py
      - pave_core/config.py
      - pave_core/runtime.py
      - pave_core/distributed.py
      - pave_core/episodes
    params:
      - sim
      - evaluate
      - runtime
      - cluster
    outs:
      - data/blind/eval
      - data/blind/media
      - data/blind/outcomes.json:
          cache: false
    metrics:
      - data/blind/metrics.json:
          cache: false

  robustness_base:
    cmd: python -m stages.cli robustness --round 0
    deps:
      - data/r0/actor
      - stages/robustness.py
      - stages/evaluate.py
      - stages/collect.py
      - stages/common.py
      - pave_core/evaluation.py
      - pave_core/media.py
      - pave_core/policy.py
      - pave_core/normalizer.py
      - pave_core/collect.py
      - pave_core/ray_backend.py
      - pave_core/models
      - pave_core/sim
      - pave_core/artifacts.py
      - pave_core/config.py
      - pave_core/runtime.py
      - pave_core/distributed.py
      - pave_core/episodes
    params:
      - sim
      - evaluate
      - robustness
      - runtime
      - cluster
    outs:
      - data/r0/robustness
    metrics:
      - data/r0/robustness.json:
          cache: false

  collect:
    foreach: ${round_ids}
    do:
      cmd: python -m stages.cli collect --round ${key}
      deps:
        - data/r${item.prev}/actor
        - stages/rollouts.py
        - stages/collect.py
        - stages/common.py
        - pave_core/collect.py
        - pave_core/ray_backend.py
        - pave_core/policy.py
        - pave_core/normalizer.py
        - pave_core/models
        - pave_core/artifacts.py
        - pave_core/config.py
        - pave_core/runtime.py
        - pave_core/distributed.py
        - pave_core/episodes
        - pave_core/sim
      params:
        - sim
        - collect_rollouts
        - runtime
        - cluster
      outs:
        - data/r${key}/rollouts

  encode:
    foreach: ${round_ids}
    do:
      cmd: python -m stages.cli encode --round ${key}
      deps:
        - data/r${key}/rollouts
        - data/r0/features
        - stages/encode.py
        - stages/common.py
        - pave_core/features.py
        - pave_core/targets.py
        - pave_core/models
        - pave_core/sim/tasks.py
        - pave_core/sim/libero_table.py
        - pave_core/artifacts.py
        - pave_core/config.py
        - pave_core/runtime.py
        - pave_core/distributed.py
        - pave_core/episodes
      params:
        - model
        - targets
        - encode
        - runtime
      outs:
        - data/r${key}/features

  pool:
    foreach: ${round_ids}
    do:
      cmd: python -m stages.cli pool --round ${key}
      deps:
        - data/r${item.prev}/pool
        - data/r${key}/features
        - stages/pool.py
        - stages/common.py
        - pave_core/pool.py
        - pave_core/features.py
        - pave_core/targets.py
        - pave_core/models
        - pave_core/sim/tasks.py
        - pave_core/sim/libero_table.py
        - pave_core/artifacts.py
        - pave_core/config.py
        - pave_core/runtime.py
        - pave_core/distributed.py
        - pave_core/episodes
      outs:
        - data/r${key}/pool

  critic:
    foreach: ${round_ids}
    do:
      cmd: python -m stages.cli critic --round ${key}
      deps:
        - data/r${key}/pool
        - data/r0/actor
        - data/r0/features  # critic.score_demonstrations
        - stages/critic.py
        - stages/common.py
        - pave_core/train
        - pave_core/normalizer.py
        - pave_core/values.py
        - pave_core/pool.py
        - pave_core/features.py
        - pave_core/targets.py
        - pave_core/models
        - pave_core/sim/tasks.py
        - pave_core/sim/libero_table.py
        - pave_core/artifacts.py
        - pave_core/config.py
        - pave_core/runtime.py
        - pave_core/distributed.py
        - pave_core/episodes
      params:
        - sim
        - critic
        - runtime
      outs:
        - data/r${key}/critic

  advantages:
    foreach: ${round_ids}
    do:
      cmd: python -m stages.cli advantages --round ${key}
      deps:
        - data/r${key}/pool
        - data/r${key}/critic
        - data/r0/actor
        - data/r0/features  # the demonstrations' advantages, where the critic scored them
        - stages/advantages.py
        - stages/common.py
        - pave_core/diagnostics.py
        - pave_core/stats.py
        - pave_core/labels.py
        - pave_core/values.py
        - pave_core/pool.py
        - pave_core/features.py
        - pave_core/targets.py
        - pave_core/models
        - pave_core/sim/tasks.py
        - pave_core/sim/libero_table.py
        - pave_core/artifacts.py
        - pave_core/config.py
        - pave_core/runtime.py
        - pave_core/distributed.py
        - pave_core/episodes
      params:
        - sim
        - advantages
      outs:
        - data/r${key}/advantages

  relabel:
    foreach: ${round_ids}
    do:
      cmd: python -m stages.cli relabel --round ${key}
      deps:
        - data/r${key}/pool
        - data/r${key}/advantages
        - data/r0/features
        - stages/relabel.py
        - stages/common.py
        - pave_core/diagnostics.py
        - pave_core/stats.py
        - pave_core/labels.py
        - pave_core/values.py
        - pave_core/pool.py
        - pave_core/features.py
        - pave_core/targets.py
        - pave_core/models
        - pave_core/sim/tasks.py
        - pave_core/sim/libero_table.py
        - pave_core/artifacts.py
        - pave_core/config.py
        - pave_core/runtime.py
        - pave_core/distributed.py
        - pave_core/episodes
      params:
        - relabel
      outs:
        - data/r${key}/labels
      metrics:
        - data/r${key}/diagnostics.json:
            cache: false

  actor:
    foreach: ${round_ids}
    do:
      cmd: python -m stages.cli actor --round ${key}
      deps:
        - data/r0/features
        - data/r0/actor
        - data/r${key}/pool
        - data/r${key}/labels
        - stages/evolve.py
        - stages/actor.py
        - stages/common.py
        - pave_core/train
        - pave_core/labels.py
        - pave_core/values.py
        - pave_core/pool.py
        - pave_core/normalizer.py
        - pave_core/features.py
        - pave_core/targets.py
        - pave_core/models
        - pave_core/sim/tasks.py
        - pave_core/sim/libero_table.py
        - pave_core/artifacts.py
        - pave_core/config.py
        - pave_core/runtime.py
        - pave_core/distributed.py
        - pave_core/episodes
        - pave_core/diagnostics.py
        - pave_core/stats.py
      params:
        - model
        - sim.image_size
        - actor
        - evolve
        - runtime
      outs:
        - data/r${key}/actor
      metrics:
        - data/r${key}/condition_use.json:
            cache: false

  evaluate:
    foreach: ${round_ids}
    do:
      cmd: python -m stages.cli evaluate --round ${key}
      deps:
        - data/r${key}/actor
        - data/r${item.prev}/success.json
        - stages/evaluate.py
        - stages/collect.py
        - stages/common.py
        - pave_core/evaluation.py
        - pave_core/media.py
        - pave_core/policy.py
        - pave_core/normalizer.py
        - pave_core/collect.py
        - pave_core/ray_backend.py
        - pave_core/models
        - pave_core/sim
        - pave_core/artifacts.py
        - pave_core/config.py
        - pave_core/runtime.py
        - pave_core/distributed.py
        - pave_core/episodes
      params:
        - sim
        - evaluate
        - runtime
        - cluster
      outs:
        - data/r${key}/eval
        - data/r${key}/media
        - data/r${key}/outcomes.json:
            cache: false
      metrics:
        - data/r${key}/metrics.json:
            cache: false
      plots:
        - data/r${key}/success.json:
            cache: false
            x: round
            y: mean

  robustness:
    foreach: ${round_ids}
    do:
      cmd: python -m stages.cli robustness --round ${key}
      deps:
        - data/r${key}/actor
        - stages/robustness.py
        - stages/evaluate.py
        - stages/collect.py
        - stages/common.py
        - pave_core/evaluation.py
        - pave_core/media.py
        - pave_core/policy.py
        - pave_core/normalizer.py
        - pave_core/collect.py
        - pave_core/ray_backend.py
        - pave_core/models
        - pave_core/sim
        - pave_core/artifacts.py
        - pave_core/config.py
        - pave_core/runtime.py
        - pave_core/distributed.py
        - pave_core/episodes
      params:
        - sim
        - evaluate
        - robustness
        - runtime
        - cluster
      outs:
        - data/r${key}/robustness
      metrics:
        - data/r${key}/robustness.json:
            cache: false

  # Table 8: the round's actor under positive, negative and null on the same evaluation states.
  conditions:
    foreach: ${round_ids}
    do:
      cmd: python -m stages.cli conditions --round ${key}
      deps:
        - data/r${key}/actor
        - data/r${key}/eval
        - stages/conditions.py
        - stages/evaluate.py
        - stages/collect.py
        - stages/common.py
        - pave_core/stats.py
        - pave_core/evaluation.py
        - pave_core/media.py
        - pave_core/policy.py
        - pave_core/normalizer.py
        - pave_core/collect.py
        - pave_core/ray_backend.py
        - pave_core/models
        - pave_core/sim
        - pave_core/artifacts.py
        - pave_core/config.py
        - pave_core/runtime.py
        - pave_core/distributed.py
        - pave_core/episodes
      params:
        - sim
        - evaluate
        - conditions
        - runtime
        - cluster
      outs:
        - data/r${key}/conditions
        - data/r${key}/condition_outcomes.json:
            cache: false
      metrics:
        - data/r${key}/conditions.json:
            cache: false

  # The report of the last round: its deps are the last round's outputs only, so lowering
  # `rounds` reruns the report and nothing else (earlier rounds are read through the layout).
  report:
    cmd: python -m stages.cli report
    deps:
      - data/r${rounds}/eval
      - data/r${rounds}/media
      - data/r${rounds}/actor
      - data/r${rounds}/critic
      - data/r${rounds}/labels
      - data/r${rounds}/robustness
      - data/r${rounds}/metrics.json
      - data/r${rounds}/robustness.json
      - data/r${rounds}/success.json
      - data/r${rounds}/diagnostics.json
      - data/r${rounds}/conditions.json
      - data/r${rounds}/condition_use.json
      - data/blind/eval
      - data/blind/metrics.json
      - stages/report.py
      - stages/conditions.py
      - stages/robustness.py
      - stages/evaluate.py
      - stages/actor.py
      - stages/collect.py
      - stages/common.py
      - pave_core/report.py
      - pave_core/stats.py
      - pave_core/diagnostics.py
      - pave_core/efficiency.py
      - pave_core/evaluation.py
      - pave_core/media.py
      - pave_core/labels.py
      - pave_core/values.py
      - pave_core/policy.py
      - pave_core/train
      - pave_core/normalizer.py
      - pave_core/features.py
      - pave_core/targets.py
      - pave_core/collect.py
      - pave_core/ray_backend.py
      - pave_core/models
      - pave_core/sim
      - pave_core/artifacts.py
      - pave_core/config.py
      - pave_core/runtime.py
      - pave_core/distributed.py
      - pave_core/episodes
    params:
      - rounds
      - sim
      - evaluate
      - report
    outs:
      - data/report:
          cache: false

# Top-level plots read files inside artifacts (no output of their own): the last round's success
# curve over rounds and its critic's calibration (predicted V against realised return, by bins).
plots:
  - data/r${rounds}/critic/calibration.json:
      x: mean_value
      y: mean_return
      title: critic calibration (last round)
