import dataclasses
import importlib.util
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pyarrow as pa
import pytest
import torch
from safetensors import safe_open

from pave_core.artifacts import ArtifactWriter, open_artifact
from pave_core.config import ActorParams, EvolveActorParams, Params, config_hash
from pave_core.efficiency import measure_online_efficiency
from pave_core.episodes.manifest import write_parquet
from pave_core.features import ENCODER_FILE, load_features
from pave_core.labels import LABELS_FILE, LABELS_SCHEMA
from pave_core.models.actor import WEIGHTS_FILE, load_actor
from pave_core.models.config import ActorConfig
from pave_core.models.tokenizer import load_tokenizer, tokenize_prompts
from pave_core.policy import load_policy
from pave_core.pool import write_pool
import pave_core.train.actor
from pave_core.train.actor import (PREDICTIVE_ONLY, TrainingPart, _chunks, _current_tokens, _gather_targets,
                                   build_training_set, condition_losses, curriculum_weights, make_batch, train_actor)
import stages.actor
import stages.evolve
from tests.fakes import FakeEnvSpec
from tests.test_features import encoded  # noqa: F401  (fixture)


def test_chunk_mask_stops_at_episode_end_and_segment_break():
    frames = pa.table({"episode_id": ["a"] * 4 + ["b"] * 2, "t": [0, 1, 2, 3, 0, 1], "segment": [0, 0, 1, 1, 0, 0],
                       "action": [[float(i)] * 7 for i in range(6)]})
    chunks, mask = _chunks(frames, horizon=3)
    assert mask.tolist() == [[True, True, False], [True, False, False], [True, True, False],
                             [True, False, False], [True, True, False], [True, False, False]]
    assert chunks[2, :, 0].tolist() == [2.0, 3.0, 0.0]  # masked steps hold zeros, not episode b


def fixture_config() -> ActorConfig:
    """The tiny actor with targets that fit the fixture's short episodes."""
    return ActorConfig.tiny().model_copy(update={"local_offset": 2, "horizon_fractions": (0.5, 1.0)})


@pytest.fixture
def restore_threads():
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def trained(encoded, tmp_path_factory):  # noqa: F811
    _, _, _, out, _ = encoded
    root = tmp_path_factory.mktemp("actor")
    with ArtifactWriter(root / "features", kind="features", stage="t", round=0, config_hash="c") as tmp:
        for f in out.iterdir():
            (tmp / f.name).write_bytes(f.read_bytes())
    features = load_features(open_artifact(root / "features"))
    config = fixture_config()
    data = build_training_set([TrainingPart(features, lambda row: "positive")], config.horizon_fractions,
                              config.chunk_size)
    (root / "actor").mkdir()
    log = train_actor(config, root / "features" / ENCODER_FILE, data, root / "actor", steps=3, batch_size=4,
                      lr=1e-3, weight_decay=0.0, warmup_steps=1, label_dropout=0.3, seed=0, log_every=1)
    return root / "actor", data, log


def test_training_writes_a_loadable_actor_and_a_log(trained):
    actor_dir, data, log = trained
    assert [row["step"] for row in log] == [0, 1, 2] and all(np.isfinite(row["loss"]) for row in log)
    assert all(row["local"] > 0 and row["mh"] > 0 for row in log)
    assert (actor_dir / "normalizer.json").is_file() and (actor_dir / "tokenizer.json").is_file()


def test_policy_loads_no_offline_weights_and_acts_like_the_actor(trained):
    actor_dir, data, _ = trained
    policy = load_policy(actor_dir)
    assert policy.actor.local_predictor is None and policy.actor.mh_predictor is None
    with safe_open(str(actor_dir / WEIGHTS_FILE), framework="pt") as weights:
        offline = [k for k in weights.keys() if "predictor" in k]
    assert offline and policy.offline_only_parameters > 0
    loaded = set(policy.actor.state_dict())
    assert not loaded & set(offline)

    observation = FakeEnvSpec(image_size=64).build("Lift").reset(3)
    chunk = policy.act(observation, "lift the red cube")
    assert chunk.shape == (20, 7) and np.all(np.abs(chunk) <= 1.0)
    # the same noise through the full training-time actor gives the same chunk
    full = load_actor(actor_dir).eval()
    n = policy.normalizer
    policy.generator.manual_seed(5)
    noise = torch.randn((1, 20, 7), generator=torch.Generator().manual_seed(5))
    ids, mask = policy._prompt("lift the red cube")
    proprio = torch.from_numpy((observation.proprio - n.proprio_mean) / n.proprio_std)[None].float()
    expected = full.act(torch.from_numpy(observation.agentview)[None], torch.from_numpy(observation.wrist)[None],
                        proprio, ids, mask, noise=noise)[0].numpy() * n.action_std + n.action_mean
    np.testing.assert_allclose(policy.act(observation, "lift the red cube"), np.clip(expected, -1, 1), atol=1e-5)


def test_guidance_one_keeps_the_policys_bytes_and_zero_is_the_null_condition(trained):
    actor_dir, _, _ = trained
    observation = FakeEnvSpec(image_size=64).build("Lift").reset(3)

    def chunk(**kwargs):
        return load_policy(actor_dir, seed=4, **kwargs).act(observation, "lift the red cube")

    plain = chunk()
    assert np.array_equal(chunk(guidance=1.0), plain)
    assert np.array_equal(chunk(guidance=0.0), chunk(condition="null"))
    assert np.array_equal(chunk(condition="null", guidance=3.0), chunk(condition="null"))  # nothing to guide away from
    guided = chunk(guidance=2.0)
    assert guided.shape == (20, 7) and not np.allclose(guided, plain, atol=1e-4)


def test_online_efficiency_times_the_guided_policy_beside_the_plain_one(trained):
    actor_dir, _, _ = trained
    observation = FakeEnvSpec(image_size=64).build("Lift").reset(3)
    measured = measure_online_efficiency(actor_dir, observation, "lift the red cube", calls=3, warmup=1)
    assert measured["calls"] == 3 and measured["p50_ms"] > 0 and measured["online_parameters"] > 0
    assert measured["guided"]["guidance"] == 2.0  # w = 1 runs one branch: the cost is timed at w = 2
    assert measured["guided"]["p50_ratio"] == round(measured["guided"]["p50_ms"] / measured["p50_ms"], 3)
    assert measure_online_efficiency(actor_dir, observation, "x", calls=2, warmup=0, guidance=3.0)["guided"]["guidance"] == 3.0


def test_mixture_shares_and_target_rows_of_two_parts(trained):
    _, single, _ = trained
    features = load_features(open_artifact(trained[0].parent / "features"))
    fractions = (0.5, 1.0)
    mixed = build_training_set([TrainingPart(features, lambda row: "positive", 0.75, "demo"),
                                TrainingPart(features, lambda row: "negative", 0.25, "pool")], fractions, 20,
                               normalizer=single.normalizer)
    n = len(single.conditions)
    assert len(mixed.conditions) == 2 * n and mixed.conditions[n:] == ["negative"] * n
    assert mixed.sample_weight[:n].sum().item() == pytest.approx(0.75)
    assert mixed.sample_weight[n:].sum().item() == pytest.approx(0.25)
    # the second part's target rows point into its own copy of the targets
    valid = single.mh_rows >= 0
    assert torch.equal(mixed.mh_rows[n:][valid], single.mh_rows[valid] + len(features.targets))
    torch.testing.assert_close(mixed.targets[mixed.mh_rows[n:][valid]], single.targets[single.mh_rows[valid]])
    torch.testing.assert_close(mixed.chunks[n:], single.chunks)
    # two members of one group share its weight per anchor, whatever each member's size
    first_only = lambda row: "positive" if row["episode_id"].endswith("0000000") else None  # noqa: E731
    grouped = build_training_set([TrainingPart(features, lambda row: "positive", 0.5, "demo"),
                                  TrainingPart(features, first_only, 0.5, "pool"),
                                  TrainingPart(features, lambda row: "negative", 0.5, "pool")], fractions, 20,
                                 normalizer=single.normalizer)
    pool_weights = grouped.sample_weight[n:]
    assert torch.allclose(pool_weights, pool_weights[0]) and pool_weights.sum().item() == pytest.approx(0.5)


def test_predictive_only_anchors_train_their_pairs_and_no_action(trained):
    """A pooled anchor whose chunk is ineligible keeps its L_local / L_MH pairs (eq. 6, 11 use the pair
    masks) and contributes nothing to L_FM (eq. 3: m^a all 0)."""
    _, single, _ = trained
    features = load_features(open_artifact(trained[0].parent / "features"))
    config = fixture_config()
    data = build_training_set([TrainingPart(features, lambda row: PREDICTIVE_ONLY)], config.horizon_fractions,
                              config.chunk_size, normalizer=single.normalizer)
    assert len(data.conditions) == len(single.conditions) and set(data.conditions) == {"null"}
    assert not data.chunk_mask.any() and torch.equal(data.mh_rows, single.mh_rows)
    batch = make_batch(data, torch.arange(len(data.conditions)), pave_core.train.actor.make_tokenizer(config), config,
                       torch.Generator().manual_seed(0), label_dropout=0.0)
    assert batch["action_mask"].sum() == 0 and batch["mh_mask"].sum() > 0 and batch["local_mask"].sum() > 0
    actor = load_actor(trained[0]).train()
    losses = actor.forward_train(batch)
    assert losses["fm"].item() == 0.0 and losses["mh"].item() > 0 and losses["local"].item() > 0
    losses["loss"].backward()
    assert actor.mh_predictor.mlp[0].weight.grad.abs().sum() > 0  # the predictive terms still train


def _two_task_features(features):
    """The fixture's features with the first episode relabelled "Short" and the rest "Long"."""
    episodes = features.frames["episode_id"].to_pylist()
    tasks = ["Short" if e == episodes[0] else "Long" for e in episodes]
    frames = features.frames.set_column(features.frames.schema.get_field_index("task"), "task", pa.array(tasks))
    return dataclasses.replace(features, frames=frames), np.array(tasks) == "Short"


def test_balance_tasks_gives_every_task_an_equal_share_of_its_group(trained):
    _, single, _ = trained
    features = load_features(open_artifact(trained[0].parent / "features"))
    two_tasks, short = _two_task_features(features)
    assert 0 < short.sum() < len(short) / 2
    uniform = build_training_set([TrainingPart(two_tasks, lambda row: "positive")], (0.5, 1.0), 20,
                                 normalizer=single.normalizer)
    assert uniform.sample_weight[short].sum().item() == pytest.approx(short.mean())
    balanced = build_training_set([TrainingPart(two_tasks, lambda row: "positive", 0.75, "demo"),
                                   TrainingPart(features, lambda row: "negative", 0.25, "pool")], (0.5, 1.0), 20,
                                  normalizer=single.normalizer, balance_tasks=True)
    n = len(short)
    assert balanced.sample_weight[:n][short].sum().item() == pytest.approx(0.375)
    assert balanced.sample_weight[:n][~short].sum().item() == pytest.approx(0.375)
    assert balanced.sample_weight[n:].sum().item() == pytest.approx(0.25)  # the pool's share is untouched


def test_curriculum_weights_keep_only_the_named_tasks_and_stay_balanced_among_them(trained):
    _, single, _ = trained
    two_tasks, short = _two_task_features(load_features(open_artifact(trained[0].parent / "features")))
    data = build_training_set([TrainingPart(two_tasks, lambda row: "positive")], (0.5, 1.0), 20,
                              normalizer=single.normalizer, balance_tasks=True)
    assert list(data.tasks) == ["Short" if s else "Long" for s in short]
    first = curriculum_weights(data, ["Short"])
    assert first[~torch.from_numpy(short)].sum().item() == 0.0 and first.sum().item() == pytest.approx(1.0)
    assert torch.allclose(first[torch.from_numpy(short)], data.sample_weight[torch.from_numpy(short)] * 2)
    assert torch.allclose(curriculum_weights(data, ["Short", "Long"]), data.sample_weight)
    with pytest.raises(ValueError, match="no anchor to train on: \\['Stack'\\]"):
        curriculum_weights(data, ["Short", "Stack"])


def test_curriculum_phase_draws_only_its_tasks_then_every_task(trained, monkeypatch, tmp_path):
    _, single, _ = trained
    features = load_features(open_artifact(trained[0].parent / "features"))
    two_tasks, short = _two_task_features(features)
    data = build_training_set([TrainingPart(two_tasks, lambda row: "positive")], (0.5, 1.0), 20,
                              normalizer=single.normalizer, balance_tasks=True)
    drawn = []

    def recording(data_, idx, *args):
        drawn.append(set(data_.tasks[idx.numpy()].tolist()))
        return make_batch(data_, idx, *args)

    monkeypatch.setattr(pave_core.train.actor, "make_batch", recording)
    config = fixture_config()
    train_actor(config, trained[0].parent / "features" / ENCODER_FILE, data, tmp_path, steps=6, batch_size=16,
                lr=1e-3, weight_decay=0.0, warmup_steps=1, label_dropout=0.3, seed=0, log_every=1,
                curriculum_tasks=["Short"], curriculum_steps=3)
    assert drawn[:3] == [{"Short"}] * 3 and all(batch == {"Short", "Long"} for batch in drawn[3:])


def _labels_artifact(path, pool, labels: list[str | None], frames: pa.Table):
    with ArtifactWriter(path, kind="labels", stage="relabel", round=1, config_hash="c", inputs=[pool]) as tmp:
        table = pa.table({"episode_id": frames["episode_id"], "task": frames["task"], "t": frames["t"],
                          "advantage": pa.nulls(len(labels), pa.float64()), "label": pa.array(labels, pa.string()),
                          "source": ["critic"] * len(labels)}, schema=LABELS_SCHEMA)
        write_parquet(table, tmp / LABELS_FILE)
    return open_artifact(path)


def test_a_rounds_pooled_anchors_labelled_no_action_train_the_predictive_losses_only(trained, tmp_path):
    demos = open_artifact(trained[0].parent / "features")
    with ArtifactWriter(tmp_path / "pool", kind="pool", stage="pool", round=1, config_hash="c") as tmp:
        write_pool(tmp, [], demos)  # the demos' features stand in for a round's rollouts
    pool = open_artifact(tmp_path / "pool")
    frames = load_features(demos).frames
    n = frames.num_rows
    labels = _labels_artifact(tmp_path / "labels", pool, ["positive", "no_action"] * (n // 2) + ["null"] * (n % 2),
                              frames)
    data = build_training_set(stages.evolve.training_parts(demos, labels, pool, demo_share=0.75), (0.5, 1.0), 20)
    demo_rows, pool_rows = np.flatnonzero(data.groups == "demo"), np.flatnonzero(data.groups == "pool")
    assert len(demo_rows) == len(pool_rows) == n
    no_action = pool_rows[1::2][:n // 2]
    assert [data.conditions[i] for i in no_action] == ["null"] * (n // 2)  # null: a prompt, never an action loss
    assert not data.chunk_mask[no_action].any() and data.chunk_mask[pool_rows[0::2]].any()
    assert (data.mh_rows[no_action] >= 0).any()  # their pairs still train L_MH
    assert torch.equal(data.chunk_mask[demo_rows[1::2]], torch.zeros_like(data.chunk_mask[demo_rows[1::2]]))
    missing = _labels_artifact(tmp_path / "old", pool, ["positive"] * (n - 1) + [None], frames)
    with pytest.raises(stages.evolve.StageError, match=r"old/labels.parquet: episode .* t=\d+: label None is none of"):
        stages.evolve.training_parts(demos, missing, pool, demo_share=0.75)


def test_the_base_actor_stage_names_a_curriculum_task_without_demonstrations(trained, tmp_path):
    features = load_features(open_artifact(trained[0].parent / "features"))
    params = Params(actor=ActorParams(curriculum_tasks=["Stack"], curriculum_steps=1))
    with pytest.raises(stages.actor.StageError, match="actor.curriculum_tasks: .*\\['Stack'\\]"):
        stages.actor.train_into(tmp_path / "actor", 0, params, "c", ActorConfig.tiny(),
                                [TrainingPart(features, lambda row: "positive")], [None])
    assert not (tmp_path / "actor").exists()


def test_only_the_base_actor_runs_the_curriculum_and_rounds_train_evolve_steps(trained, monkeypatch, tmp_path):
    demos = open_artifact(trained[0].parent / "features")
    seen = []

    def capture(*args, **kwargs):
        seen.append((kwargs["steps"], kwargs["curriculum_tasks"], kwargs["curriculum_steps"]))
        raise RuntimeError("captured")

    monkeypatch.setattr(stages.actor, "train_actor", capture)
    params = Params(actor=ActorParams(steps=9, curriculum_tasks=["Lift"], curriculum_steps=5),
                    evolve=EvolveActorParams(steps=4))
    lift = load_features(demos)  # the fixture's episodes are Lift's
    for init_from in (None, SimpleNamespace(path=trained[0])):
        with pytest.raises(RuntimeError, match="captured"):
            stages.actor.train_into(tmp_path / f"actor-{init_from is None}", 0, params, "c", ActorConfig.tiny(),
                                    [TrainingPart(lift, lambda row: "positive")], [demos], init_from=init_from)
    assert seen == [(9, ["Lift"], 5), (4, (), 0)]


def test_shifted_copies_reach_batches_in_place_of_the_clean_tokens(trained):
    _, single, _ = trained
    features = load_features(open_artifact(trained[0].parent / "features"))
    # copy k of every anchor holds the constant k + 1, so a batch shows which copy each anchor drew
    copies = torch.arange(1, 4, dtype=torch.float16)[None, :, None, None].expand(len(features.current), 3,
                                                                              *features.current.shape[1:])
    shifted = dataclasses.replace(features, shifted=copies.clone())
    data = build_training_set([TrainingPart(shifted, lambda row: "positive")], (0.5, 1.0), 20,
                              normalizer=single.normalizer)
    idx = torch.arange(len(data.conditions)).repeat(20)
    tokens = _current_tokens(data, idx, torch.Generator().manual_seed(0))
    drawn = [0 if torch.equal(token, data.current[j].float()) else int(token[0, 0])
             for token, j in zip(tokens, idx.tolist())]
    assert set(drawn) == {0, 1, 2, 3}  # the clean tokens and every copy
    assert torch.equal(_current_tokens(single, idx, torch.Generator()), single.current[idx].float())
    with pytest.raises(ValueError, match="shift_copies"):
        build_training_set([TrainingPart(shifted, lambda row: "positive"), TrainingPart(features, lambda row: "null")],
                           (0.5, 1.0), 20, normalizer=single.normalizer)


def test_range_scaled_chunks_lie_in_minus_one_to_one_and_the_stage_passes_the_setting(trained, monkeypatch):
    features = load_features(open_artifact(trained[0].parent / "features"))
    data = build_training_set([TrainingPart(features, lambda row: "positive")], (0.5, 1.0), 20,
                              action_scaling="range")
    valid = data.chunks[data.chunk_mask]
    assert valid.min().item() >= -1.0 - 1e-6 and valid.max().item() <= 1.0 + 1e-6
    assert valid.abs().max().item() == pytest.approx(1.0)  # an extreme action reaches the bound

    seen = {}

    def capture(*args, **kwargs):
        seen.update(kwargs)
        raise RuntimeError("captured")

    monkeypatch.setattr(stages.actor, "build_training_set", capture)
    params = Params(actor=ActorParams(action_scaling="range"))
    with pytest.raises(RuntimeError, match="captured"):
        stages.actor.train_into(trained[0].parent / "unused", 0, params, "c", ActorConfig.tiny(), [], [None])
    assert seen["action_scaling"] == "range"


def test_the_actor_stage_trains_on_the_actor_threads_param_and_warns_of_passive_openmp(trained, monkeypatch,
                                                                                      capsys, restore_threads):
    seen = []
    monkeypatch.setenv("OMP_WAIT_POLICY", "passive")

    def capture(*args, **kwargs):
        seen.append(torch.get_num_threads())
        raise RuntimeError("captured")

    monkeypatch.setattr(stages.actor, "build_training_set", capture)
    with pytest.raises(RuntimeError, match="captured"):
        stages.actor.train_into(trained[0].parent / "unused", 0, Params(actor=ActorParams(threads=2)), "c",
                                ActorConfig.tiny(), [], [None])
    assert seen == [2]
    assert "warning: actor.threads=2 under OMP_WAIT_POLICY=PASSIVE" in capsys.readouterr().out


def test_two_thread_training_repeats_byte_for_byte(trained, tmp_path, restore_threads):
    _, data, _ = trained
    torch.set_num_threads(2)
    for run in ("a", "b"):
        train_actor(fixture_config(), trained[0].parent / "features" / ENCODER_FILE, data, tmp_path / run, steps=3,
                    batch_size=16, lr=1e-3, weight_decay=0.0, warmup_steps=1, label_dropout=0.3, seed=0,
                    log_every=1)
    assert (tmp_path / "a" / WEIGHTS_FILE).read_bytes() == (tmp_path / "b" / WEIGHTS_FILE).read_bytes()


def test_the_blind_control_differs_from_the_base_actor_in_use_vision_alone():
    params = Params()
    blind = stages.actor.blind_control(params)
    assert params.actor.use_vision and not blind.actor.use_vision
    assert blind.model_dump() == {**params.model_dump(), "actor": {**params.actor.model_dump(), "use_vision": False}}
    assert config_hash(blind, stages.actor.READS) != config_hash(params, stages.actor.READS)


def test_condition_losses_are_the_training_fm_term_of_each_chunk_under_each_condition(trained):
    """pave_core.diagnostics.condition_use reads these: chunk i under condition c must be exactly the
    L_FM that training computes for that chunk, prompt and (noise, tau) draw."""
    actor_dir, data, _ = trained
    actor = load_actor(actor_dir).eval()
    tokenizer = load_tokenizer(actor_dir)
    rows = np.array([0, 3, 5])
    losses = condition_losses(actor, data, tokenizer, rows, draws=1, seed=7)
    generator = torch.Generator().manual_seed(7)
    noise, tau = torch.randn((1, 3, *data.chunks.shape[1:]), generator=generator), torch.rand((1, 3), generator=generator)
    for condition in ("positive", "negative", "null"):
        for k, i in enumerate(rows.tolist()):
            ids, mask = tokenize_prompts(tokenizer, [data.instructions[i]], [condition])
            batch = {"current_tokens": data.current[[i]].float(), "prompt_ids": ids, "prompt_mask": mask,
                     "actions": data.chunks[[i]], "action_mask": data.chunk_mask[[i]].float(),
                     "proprio": data.proprio[[i]], "noise": noise[0, [k]], "tau": tau[0, [k]]}
            batch["local_targets"], batch["local_mask"] = _gather_targets(data, data.local_row[[i]])
            batch["mh_targets"], batch["mh_mask"] = _gather_targets(data, data.mh_rows[[i]])
            with torch.no_grad():
                fm = actor.forward_train(batch)["fm"].item()
            assert losses[condition][k] == pytest.approx(fm, rel=1e-5)
    assert not np.allclose(losses["positive"], losses["negative"])  # the prompt reaches the velocities
    assert list(data.groups[:2]) == ["all", "all"] and data.episodes[0].startswith("r0-")


def test_the_ddp_benchmarks_synthetic_training_set_builds_batches():
    """benchmarks/bench_ddp.py builds a TrainingSet by hand; a field added here must reach it."""
    root = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root / "benchmarks"))  # it imports its neighbour results_file
    try:
        spec = importlib.util.spec_from_file_location("bench_ddp", root / "benchmarks" / "bench_ddp.py")
        bench = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(bench)
    finally:
        sys.path.remove(str(root / "benchmarks"))
    config = ActorConfig.tiny()
    data = bench.synthetic_set(config, anchors=8)
    assert len(data.groups) == len(data.episodes) == len(data.conditions) == 8
    batch = make_batch(data, torch.arange(4), pave_core.train.actor.make_tokenizer(config), config,
                       torch.Generator().manual_seed(0), label_dropout=0.0)
    assert batch["actions"].shape == (4, config.chunk_size, 7)
