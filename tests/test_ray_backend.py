"""The Ray backend against local processes: the same bytes; a dead worker retried, then censored.
Runs a local Ray instance on 2 CPUs."""

import pytest

from pave_core.artifacts import open_artifact
from pave_core.collect import collect_to_artifact
from pave_core.episodes.manifest import MANIFEST_FILE, read_manifest
from pave_core.episodes.mcap_episode import read_episode
from pave_core.ray_backend import RayBackend
from tests.fakes import FakeControllerSpec, FakeEnvSpec
from tests.test_collect import JOBS, _collect, _settings

ray = pytest.importorskip("ray")


@pytest.fixture(scope="module")
def local_ray():
    """One instance for the module (a start costs seconds); ray_map joins it and leaves it running."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


def _ray_collect(dest, env=FakeEnvSpec(), jobs=JOBS, max_retries=2):
    return collect_to_artifact(dest, jobs, FakeControllerSpec(), _settings(env), workers=2, stage="collect",
                               round=0, backend=RayBackend(max_retries=max_retries))


def test_ray_collection_is_byte_identical_to_local_processes(tmp_path, local_ray):
    local, remote = _collect(tmp_path / "local", workers=2), _ray_collect(tmp_path / "ray")
    for name in ["ARTIFACT.json", MANIFEST_FILE] + [f"episodes/{j.episode_id}.mcap" for j in JOBS]:
        assert (local / name).read_bytes() == (remote / name).read_bytes(), name


def test_a_killed_worker_is_retried_then_its_episode_recorded_censored(tmp_path, local_ray):
    jobs = JOBS[:4]  # Lift states 0-3
    env = FakeEnvSpec(die_once_ids=frozenset({1}), die_ids=frozenset({2}), marker_dir=str(tmp_path))
    dest = _ray_collect(tmp_path / "ray", env, jobs, max_retries=1)
    manifest = read_manifest(open_artifact(dest), "demo")
    outcome = dict(zip(manifest["init_state_id"], zip(manifest["outcome"], manifest["length"])))
    assert outcome == {0: ("success", 3), 1: ("success", 4), 2: ("censored", 0), 3: ("success", 6)}
    # the retried episode is the one an undisturbed worker writes; the lost one is an empty record
    plain = _collect(tmp_path / "plain", jobs=jobs)
    assert (dest / f"episodes/{jobs[1].episode_id}.mcap").read_bytes() == \
        (plain / f"episodes/{jobs[1].episode_id}.mcap").read_bytes()
    lost = read_episode(dest / f"episodes/{jobs[2].episode_id}.mcap")
    assert lost.meta.outcome == "censored" and lost.meta.length == 0 and len(lost.actions) == 0
