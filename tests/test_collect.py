import dataclasses
import os
import signal
import subprocess
import sys
import time

import numpy as np
import polars as pl
import pytest

from pave_core.artifacts import open_artifact
from pave_core.collect import CollectSettings, EpisodeJob, collect_to_artifact, keep_simulators, staging_dir
from pave_core.episodes.manifest import MANIFEST_FILE, read_manifest
from pave_core.episodes.mcap_episode import MissingImagesError, read_episode
from pave_core.episodes.splits import init_state_ids
from tests.fakes import FakeControllerSpec, FakeEnv, FakeEnvSpec

JOBS = [EpisodeJob(task, state, "demo", 0) for task in ("Lift", "Stack") for state in init_state_ids("demo", 4)]


def _settings(env=FakeEnvSpec(), config="c" * 64):
    return CollectSettings(env=env, horizons={"Lift": 10, "Stack": 10}, config_hash=config)


def _collect(dest, workers=1, env=FakeEnvSpec(), on_episode=None, jobs=JOBS):
    return collect_to_artifact(dest, jobs, FakeControllerSpec(), _settings(env), workers=workers,
                               stage="collect", round=0, on_episode=on_episode)


def test_collection_artifact_and_manifest(tmp_path):
    dest = _collect(tmp_path / "demo")
    artifact = open_artifact(dest, kind="collection")
    artifact.verify()
    manifest = read_manifest(artifact, "demo")
    assert manifest.columns == ["episode_id", "task", "instruction", "init_state_id", "split", "round",
                                "policy_version", "action_source", "outcome", "length", "strategy", "behaviour", "file",
                                "sha256"]
    assert manifest.height == 8 and set(manifest["outcome"]) == {"success"}
    assert manifest.filter(pl.col("init_state_id") == 2)["length"].to_list() == [5, 5]  # 3 + 2 % 4
    row = manifest.row(0, named=True)
    assert read_episode(dest / row["file"]).meta.episode_id == row["episode_id"]
    assert not staging_dir(dest, "c" * 64).exists()


def test_byte_identical_whatever_the_worker_count(tmp_path):
    one = _collect(tmp_path / "one", workers=1)
    two = _collect(tmp_path / "two", workers=2)
    for name in ["ARTIFACT.json", MANIFEST_FILE] + [f"episodes/{j.episode_id}.mcap" for j in JOBS]:
        assert (one / name).read_bytes() == (two / name).read_bytes(), name


def test_collections_inside_keep_simulators_build_each_simulator_once_and_change_no_byte(tmp_path, monkeypatch):
    plain = [_collect(tmp_path / f"plain-{i}") for i in range(2)]
    built, closed = [], []
    build, close = FakeEnvSpec.build, FakeEnv.close
    monkeypatch.setattr(FakeEnvSpec, "build", lambda self, task: built.append(task) or build(self, task))
    monkeypatch.setattr(FakeEnv, "close", lambda self: closed.append(self) or close(self))
    with keep_simulators():
        kept = [_collect(tmp_path / f"kept-{i}") for i in range(2)]
        assert closed == []
    assert built == ["Lift", "Stack"] and len(closed) == 2
    _collect(tmp_path / "after")  # outside the block: built again, closed when done
    assert built == ["Lift", "Stack"] * 2 and len(closed) == 4
    for a, b in zip(plain, kept):
        for name in [MANIFEST_FILE] + [f"episodes/{j.episode_id}.mcap" for j in JOBS]:
            assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_without_all_frames_only_the_images_the_controller_reads_are_rendered_and_kept(tmp_path):
    every = _collect(tmp_path / "every")
    settings = dataclasses.replace(_settings(), all_frames=False)
    read = collect_to_artifact(tmp_path / "read", JOBS, FakeControllerSpec(), settings, workers=1,
                               stage="evaluate", round=0)
    for job in JOBS:
        path = read / f"episodes/{job.episode_id}.mcap"
        a, b = read_episode(every / f"episodes/{job.episode_id}.mcap"), read_episode(path)
        assert a.meta == b.meta and a.image_steps.tolist() == list(range(a.meta.length + 1))
        for field in ("actions", "proprio", "object_pos", "rewards", "success"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        # the fake controller replans every 3 steps (and asserts it was given images then)
        assert b.image_steps.tolist() == list(range(0, a.meta.length + 1, 3))
        for view in ("global", "wrist"):
            np.testing.assert_array_equal(b.images[view], a.images[view][b.image_steps])
        with pytest.raises(MissingImagesError, match=job.episode_id):
            b.require_every_image(path)


def test_failure_and_censored_outcomes(tmp_path):
    env = FakeEnvSpec(never=frozenset({1}), nan_ids=frozenset({2}), nan_at=2)
    manifest = read_manifest(open_artifact(_collect(tmp_path / "d", env=env)), "demo")
    outcome = dict(zip(manifest["episode_id"], zip(manifest["outcome"], manifest["length"])))
    assert outcome["r0-Lift-0000001"] == ("failure", 10)  # ran to the horizon
    assert outcome["r0-Lift-0000002"] == ("censored", 1)  # kept up to the last finite observation
    assert outcome["r0-Lift-0000000"] == ("success", 3)


KILLED_COLLECTION = """
import sys
from pathlib import Path
from tests.test_collect import _collect
from tests.fakes import FakeEnvSpec
_collect(Path(sys.argv[1]), env=FakeEnvSpec(step_seconds=0.05))
"""


def test_killed_collection_resumes_with_only_the_missing_episodes(tmp_path):
    dest = tmp_path / "demo"
    staged = staging_dir(dest, "c" * 64) / "episodes"
    proc = subprocess.Popen([sys.executable, "-c", KILLED_COLLECTION, str(dest)], cwd=os.getcwd(),
                            stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while len(list(staged.glob("*.mcap"))) < 3 and time.time() < deadline:
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not dest.exists()
    finished = {p.name: p.read_bytes() for p in staged.glob("*.mcap")}
    assert 3 <= len(finished) < len(JOBS)

    collected = []
    _collect(dest, on_episode=lambda meta: collected.append(meta.episode_id))
    assert len(collected) == len(JOBS) - len(finished)
    assert not {f"{e}.mcap" for e in collected} & set(finished)
    for name, data in finished.items():
        assert (dest / "episodes" / name).read_bytes() == data
    uninterrupted = _collect(tmp_path / "fresh")
    assert (uninterrupted / MANIFEST_FILE).read_bytes() == (dest / MANIFEST_FILE).read_bytes()


def test_staging_is_keyed_by_the_input_artifacts(tmp_path):
    from pave_core.artifacts import ArtifactWriter, open_artifact

    for name in ("actor_a", "actor_b"):
        with ArtifactWriter(tmp_path / name, kind="actor", stage="actor", round=0, config_hash=name) as tmp:
            (tmp / "w").write_bytes(name.encode())
    a, b = open_artifact(tmp_path / "actor_a"), open_artifact(tmp_path / "actor_b")
    dest = tmp_path / "rollouts"
    assert staging_dir(dest, "c" * 64, [a]) != staging_dir(dest, "c" * 64, [b]) != staging_dir(dest, "c" * 64)


def test_a_finished_collection_leaves_no_staging_behind(tmp_path):
    _collect(tmp_path / "demo")
    assert not (tmp_path / ".staging").exists()


def test_a_collection_clears_a_dead_runs_staging_of_its_destination_only(tmp_path):
    dest = tmp_path / "eval"
    dead = staging_dir(dest, "d" * 64) / "episodes"  # a killed run's, under other params: never reusable
    beside = staging_dir(tmp_path / "eval-dev", "d" * 64) / "episodes"  # another destination's, maybe running
    for staged in (dead, beside):
        staged.mkdir(parents=True)
        (staged / f"{JOBS[0].episode_id}.mcap").write_bytes(b"an episode")
    _collect(dest)
    assert not dead.parent.exists() and (beside / f"{JOBS[0].episode_id}.mcap").is_file()
    assert sorted(p.name for p in (tmp_path / ".staging").iterdir()) == [beside.parent.name]


def test_resume_discards_corrupt_and_foreign_episodes(tmp_path):
    dest = tmp_path / "demo"
    staged = staging_dir(dest, "c" * 64) / "episodes"
    staged.mkdir(parents=True)
    (staged / f"{JOBS[0].episode_id}.mcap").write_bytes(b"truncated junk")
    collected = []
    _collect(dest, on_episode=lambda meta: collected.append(meta.episode_id))
    assert len(collected) == len(JOBS)


def test_a_stalled_rollout_is_finished_by_the_scripted_expert_as_correction_steps(tmp_path):
    """Simulated corrections: state 1 never progresses, so after correct_after steps the expert
    takes over; state 0 progresses and stays the policy's."""
    jobs = [EpisodeJob("Lift", state, "evolution", 1) for state in init_state_ids("evolution", 2)]
    env = FakeEnvSpec(never=frozenset({jobs[1].init_state_id}))
    settings = dataclasses.replace(_settings(env), correct_after=3)
    dest = collect_to_artifact(tmp_path / "rollouts", jobs, FakeControllerSpec("fake-policy", "policy"), settings,
                               workers=1, stage="collect", round=1)
    progressing, stalled = (read_episode(dest / f"episodes/{j.episode_id}.mcap") for j in jobs)
    assert set(progressing.action_source) == {"policy"} and progressing.meta.outcome == "success"
    assert stalled.action_source == ["policy"] * 3 + ["correction"] * 7  # stalled at the 3rd flat step
    assert stalled.policy_version == ["fake-policy"] * 3 + ["expert"] * 7
    assert stalled.meta.action_source == "policy" and stalled.meta.length == 10
    off = collect_to_artifact(tmp_path / "off", jobs, FakeControllerSpec("fake-policy", "policy"), _settings(env),
                              workers=1, stage="collect", round=1)
    assert set(read_episode(off / f"episodes/{jobs[1].episode_id}.mcap").action_source) == {"policy"}


def test_attempts_from_one_state_share_its_start_and_draw_their_own_noise(tmp_path):
    """Repeated attempts (collect_rollouts.attempts_per_state): the same initial observation, an
    episode id and controller seed each; attempt 0 keeps a one-attempt collection's id and bytes."""
    state = init_state_ids("evolution", 1)[0]
    jobs = [EpisodeJob("Lift", state, "evolution", 1, attempt) for attempt in range(3)]
    spec = FakeControllerSpec("fake-policy", "policy", seeded=True)
    dest = collect_to_artifact(tmp_path / "attempts", jobs, spec, _settings(), workers=1, stage="collect", round=1)
    episodes = [read_episode(dest / f"episodes/{job.episode_id}.mcap") for job in jobs]
    assert [job.episode_id for job in jobs] == [f"r1-Lift-{state:07d}", f"r1-Lift-{state:07d}-a1",
                                                f"r1-Lift-{state:07d}-a2"]
    assert len({job.episode_seed for job in jobs} | set(init_state_ids("evolution", 1000))) == 1002
    assert all(np.array_equal(e.proprio[0], episodes[0].proprio[0]) for e in episodes)
    assert len({e.actions[0].tobytes() for e in episodes}) == 3
    one = collect_to_artifact(tmp_path / "one", [EpisodeJob("Lift", state, "evolution", 1)], spec, _settings(),
                              workers=1, stage="collect", round=1)
    name = f"episodes/{jobs[0].episode_id}.mcap"
    assert (one / name).read_bytes() == (dest / name).read_bytes()
