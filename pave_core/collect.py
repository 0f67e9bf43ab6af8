"""Parallel, resumable episode collection into a collection artifact (episodes + manifest).

Episodes are independent jobs (task, init_state_id, attempt): a job's bytes depend only on the job, the
controller and the params, never on which worker ran it or in what order, so any number of
workers gives byte-identical artifacts. Finished episodes land in a staging directory next to the
destination (outside any DVC output, which DVC deletes before a rerun); a rerun after a kill
re-reads them, keeps those that are complete and made with the same config hash, and collects the
rest. Only when every job is done is the artifact assembled (hard links, no copy) and renamed
into place; then the staging directory goes, and ``.staging`` with it once empty. A collection of
the same destination from other params or another actor removes a dead run's staging as it starts.

Backends: local worker processes (``backend`` None), or Ray tasks, one per episode
(pave_core/ray_backend.py), whose workers send each finished episode back as bytes, so they need
no file system shared with the driver. An episode whose Ray worker died on every retry is recorded
``censored`` with no step (kept in the manifest, never trained on) and the collection completes.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import re
import shutil
import tempfile
import time
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Protocol, Sequence

import numpy as np
from tqdm import tqdm

from pave_core.artifacts import Artifact, ArtifactWriter, sha256_file, sha256_json, write_bytes_atomic
from pave_core.episodes.manifest import MANIFEST_FILE, manifest_row, write_manifest
from pave_core.episodes.mcap_episode import CorruptEpisodeError, EpisodeMeta, EpisodeWriter, read_episode
from pave_core.episodes.splits import SPLIT_BLOCK, SPLITS, episode_id
from pave_core.ray_backend import RayBackend, TaskLost, ray_map
from pave_core.sim.behaviour import episode_behaviour
from pave_core.sim.families import make_env, make_expert
from pave_core.sim.tasks import Strategy, get_task

EPISODES_DIR = "episodes"
CORRECTION_POLICY_VERSION = "expert"  # the scripted expert that corrects stalled rollouts
# Past every split's ids: attempt k > 0 of a state seeds its controller with an id no state has.
_ATTEMPT_SEED_STRIDE = len(SPLITS) * SPLIT_BLOCK


@dataclass(frozen=True)
class EpisodeJob:
    """One episode: ``task`` from initial state ``init_state_id``; ``attempt`` numbers the episodes
    of one state (rollouts, each with its own controller noise, or demonstrations, one per
    ``strategy`` the scripted expert follows; None for a policy)."""
    task: str
    init_state_id: int
    split: str
    round: int
    attempt: int = 0
    strategy: Strategy | None = None

    @property
    def episode_id(self) -> str:
        return episode_id(self.round, self.task, self.init_state_id, self.attempt)

    @property
    def episode_seed(self) -> int:
        """What the controller reseeds from: the state's id for attempt 0, so one-attempt
        collections keep their bytes, and an id of no state for the later attempts."""
        return self.init_state_id + self.attempt * _ATTEMPT_SEED_STRIDE


class Controller(Protocol):
    action_source: str
    policy_version: str

    def reset(self, observation, episode_seed: int, instruction: str) -> None:
        """Start an episode given ``instruction``; a stochastic controller reseeds from
        ``episode_seed`` so an episode's bytes do not depend on which worker ran it or what it
        ran before."""

    def act(self, observation) -> np.ndarray: ...

    def reads_images_next(self) -> bool:
        """Whether the next ``act`` looks at the camera images of the observation it is given."""


class ControllerSpec(Protocol):
    """A picklable recipe for a controller, built once per task inside each worker (and per
    strategy, for the scripted experts: ``build(task, strategy)`` where a job names one)."""

    policy_version: str
    action_source: str  # what its controller's is

    def build(self, task: str) -> Controller: ...


class _ExpertController:
    """A scripted expert: the demonstrations' controller, or (``action_source`` "correction") the
    one that takes a stalled rollout over."""

    def __init__(self, task: str, policy_version: str, action_source: str = "expert",
                 strategy: Strategy = "direct") -> None:
        self.expert, self.policy_version, self.action_source = make_expert(task, strategy), policy_version, action_source

    def reset(self, observation, episode_seed: int, instruction: str) -> None:
        self.expert.reset(observation)  # scripted experts are deterministic

    def act(self, observation) -> np.ndarray:
        return self.expert.act(observation)

    def reads_images_next(self) -> bool:
        return False  # waypoints from the simulator's object state


@dataclass(frozen=True)
class ExpertSpec:
    """The scripted experts; a job's ``strategy`` picks which one acts (build(task, strategy))."""

    policy_version: str = "expert"
    action_source = "expert"

    def build(self, task: str, strategy: Strategy = "direct") -> Controller:
        return _ExpertController(task, self.policy_version, strategy=strategy)


class EnvSpec(Protocol):
    """A picklable recipe for a simulator, built inside each worker: plain (``SimEnvSpec``) or
    perturbed (``pave_core.sim.perturbations.PerturbedEnvSpec``). The env's ``instruction`` is
    what the controller is given and the episode records."""

    image_size: int

    def build(self, task: str): ...


@dataclass(frozen=True)
class SimEnvSpec:
    image_size: int = 64

    def build(self, task: str):
        return make_env(task, image_size=self.image_size)


@dataclass(frozen=True)
class CollectSettings:
    env: EnvSpec
    horizons: dict[str, int]  # task -> max steps (M_task)
    config_hash: str
    # False: render and keep only the images the controller reads (a policy's decision steps:
    # the first observation, then every execute_steps-th), for collections nobody encodes, like
    # held-out evaluation. The actions are the same either way, at 2.1-2.7x fewer seconds per
    # episode here (benchmarks/bench_collect.py --policy).
    all_frames: bool = True
    # Simulated corrections: after this many steps without task progress (env.progress() rising
    # by correct_min_progress over its best), the scripted expert takes over (0 = never).
    correct_after: int = 0
    correct_min_progress: float = 0.02


class StallWatch:
    """Counts steps since task progress last rose by ``min_gain`` over its best so far."""

    def __init__(self, steps: int, min_gain: float, progress: float) -> None:
        self.steps, self.min_gain, self.best, self.since = steps, min_gain, progress, 0

    def stalled(self, progress: float) -> bool:
        if progress >= self.best + self.min_gain:
            self.best, self.since = progress, 0
        else:
            self.since += 1
        return self.since >= self.steps


def _finite(*arrays: np.ndarray) -> bool:
    return all(np.all(np.isfinite(np.asarray(a, dtype=np.float64))) for a in arrays)


def run_episode(env, controller: Controller, job: EpisodeJob, settings: CollectSettings, path: Path,
                corrector: Controller | None = None) -> EpisodeMeta:
    """Roll one episode out and write it. An environment error or a non-finite action or
    observation ends it as ``censored`` at the last good observation (kept, never trained on).
    With ``corrector`` and settings.correct_after, a rollout that stalls is finished by it."""
    writer = EpisodeWriter(path)
    outcome, steps = "failure", 0
    acting = controller
    eef, objects, actions = [], [], []  # the privileged trajectory the behaviour is read from
    try:
        try:
            observation = env.reset(job.init_state_id)
            controller.reset(observation, job.episode_seed, env.instruction)
            watch = (StallWatch(settings.correct_after, settings.correct_min_progress, env.progress())
                     if corrector is not None and settings.correct_after else None)
        except Exception:
            writer.abort()
            raise
        writer.add_observation(observation)
        eef.append(observation.eef_pos)
        objects.append(observation.object_pos)
        for _ in range(settings.horizons[job.task]):
            try:
                action = np.asarray(acting.act(observation), dtype=np.float32)
                if action.shape != (7,) or not _finite(action):
                    outcome = "censored"
                    break
                result = env.step(np.clip(action, -1.0, 1.0),
                                  render=settings.all_frames or acting.reads_images_next())
                stalled = watch is not None and acting is controller and watch.stalled(env.progress())
            except Exception:  # a simulator instability is data about the run, not a crash
                outcome = "censored"
                break
            obs = result.observation
            if not _finite(obs.eef_pos, obs.eef_quat, obs.gripper_qpos, obs.object_pos, result.reward):
                outcome = "censored"
                break
            writer.add_step(np.clip(action, -1.0, 1.0), result.reward, result.success,
                            acting.action_source, acting.policy_version)
            writer.add_observation(obs)
            eef.append(obs.eef_pos)
            objects.append(obs.object_pos)
            actions.append(np.clip(action, -1.0, 1.0))
            observation = obs
            steps += 1
            if result.success:
                outcome = "success"
                break
            if stalled:  # the expert finishes from here: a new provenance segment
                acting = corrector
                acting.reset(observation, job.episode_seed, env.instruction)
        meta = EpisodeMeta(
            episode_id=job.episode_id, task=job.task, instruction=env.instruction,
            init_state_id=job.init_state_id, split=job.split, round=job.round,
            policy_version=controller.policy_version, action_source=controller.action_source,
            outcome=outcome, length=steps, config_hash=settings.config_hash,
            image_size=settings.env.image_size, strategy=job.strategy,
            behaviour=episode_behaviour(job.task, np.array(eef), np.array(objects),
                                        np.array(actions, np.float32).reshape(-1, 7)))
        writer.finish(meta)
        return meta
    except BaseException:
        writer.abort()
        raise


_KEPT_SIMULATORS: dict[tuple[EnvSpec, str], object] | None = None


@contextmanager
def keep_simulators() -> Iterator[None]:
    """Collections run in this process inside the block build each (env spec, task) simulator once
    and share it (2-8 s a build here): several roll-outs of one actor on the same states, like the
    conditions stage's. An episode's bytes never depend on what its simulator ran before (see the
    module docstring), so sharing changes no byte. The simulators close when the block ends."""
    global _KEPT_SIMULATORS
    if _KEPT_SIMULATORS is not None:  # nested: the outer block owns them
        yield
        return
    _KEPT_SIMULATORS = {}
    try:
        yield
    finally:
        simulators, _KEPT_SIMULATORS = _KEPT_SIMULATORS, None
        for env in simulators.values():
            env.close()


def _simulator(env: EnvSpec, task: str):
    if _KEPT_SIMULATORS is None:
        return env.build(task)
    if (env, task) not in _KEPT_SIMULATORS:
        _KEPT_SIMULATORS[env, task] = env.build(task)
    return _KEPT_SIMULATORS[env, task]


def _release(env) -> None:
    """Close ``env`` unless a keep_simulators() block owns it."""
    if not any(env is kept for kept in (_KEPT_SIMULATORS or {}).values()):
        env.close()


class _Worker:
    """Per-process state: one simulator at a time, rebuilt when the task changes, and its task's
    controller for each strategy the jobs name."""

    def __init__(self, spec: ControllerSpec, settings: CollectSettings, staging: Path) -> None:
        self.spec, self.settings, self.staging = spec, settings, staging
        self.task: str | None = None
        self.env = None
        self.controllers: dict[Strategy | None, Controller] = {}
        self.corrector: Controller | None = None

    def __call__(self, job: EpisodeJob) -> EpisodeMeta:
        if job.task != self.task:
            if self.env is not None:
                _release(self.env)
            self.env = _simulator(self.settings.env, job.task)
            self.controllers = {}
            if self.settings.correct_after:
                self.corrector = _ExpertController(job.task, CORRECTION_POLICY_VERSION, "correction")
            self.task = job.task
        if job.strategy not in self.controllers:
            self.controllers[job.strategy] = (self.spec.build(job.task) if job.strategy is None
                                              else self.spec.build(job.task, job.strategy))
        path = self.staging / EPISODES_DIR / f"{job.episode_id}.mcap"
        return run_episode(self.env, self.controllers[job.strategy], job, self.settings, path, self.corrector)

    def close(self) -> None:
        if self.env is not None:
            _release(self.env)
            self.env, self.task = None, None


_WORKER: _Worker | None = None


def _init_worker(spec: ControllerSpec, settings: CollectSettings, staging: Path) -> None:
    global _WORKER
    # Simulator and torch share two cores: one torch thread, and idle OpenMP threads that sleep.
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    _WORKER = _Worker(spec, settings, staging)


def _run_job(job: EpisodeJob) -> EpisodeMeta:
    assert _WORKER is not None
    return _WORKER(job)


_RAY_STAGING: tempfile.TemporaryDirectory | None = None


def _ray_episode(spec: ControllerSpec, settings: CollectSettings, job: EpisodeJob) -> tuple[EpisodeMeta, bytes]:
    """One episode as a Ray task. The worker process keeps its simulator and controller between
    tasks (rebuilt when the task or the collection changes), like a local worker; the episode is
    written to its own temp dir and returned as bytes."""
    global _RAY_STAGING
    if _WORKER is None or (_WORKER.spec, _WORKER.settings) != (spec, settings):
        if _WORKER is not None:
            _WORKER.close()
        _RAY_STAGING = _RAY_STAGING or tempfile.TemporaryDirectory(prefix="pave-episodes-")
        _init_worker(spec, settings, Path(_RAY_STAGING.name))
    meta = _run_job(job)
    path = Path(_RAY_STAGING.name) / EPISODES_DIR / f"{job.episode_id}.mcap"
    data = path.read_bytes()
    path.unlink()
    return meta, data


def _lost_episode(job: EpisodeJob, spec: ControllerSpec, settings: CollectSettings, path: Path) -> EpisodeMeta:
    """The record of an episode whose worker died on every try: censored, no step, the task's own
    instruction (a perturbed one died with the simulator that drew it)."""
    meta = EpisodeMeta(
        episode_id=job.episode_id, task=job.task, instruction=get_task(job.task).instruction,
        init_state_id=job.init_state_id, split=job.split, round=job.round, policy_version=spec.policy_version,
        action_source=spec.action_source, outcome="censored", length=0, config_hash=settings.config_hash,
        image_size=settings.env.image_size)
    EpisodeWriter(path).finish(meta)
    return meta


_STAGING_KEY = 16  # hex digits of the key that names a staging directory


def staging_dir(dest: Path, config_hash: str, inputs: Sequence[Artifact] = ()) -> Path:
    """Where a collection's finished episodes wait: keyed by its params and its input artifacts
    (the actor rolled out), so a rerun after the actor changed never reuses the old actor's episodes."""
    key = sha256_json([config_hash] + [a.hash for a in inputs])
    return dest.parent / ".staging" / f"{dest.name}-{key[:_STAGING_KEY]}"


def _dead_stagings(dest: Path, staging: Path) -> list[Path]:
    """Staging directories of ``dest`` under another key than ``staging``'s: a killed run's, made
    from other params or another actor, whose episodes no later run can reuse. Another
    destination's (``eval-dev`` beside ``eval``) never matches."""
    if not staging.parent.is_dir():
        return []
    name = re.compile(rf"{re.escape(dest.name)}-[0-9a-f]{{{_STAGING_KEY}}}")
    return [path for path in staging.parent.iterdir() if path != staging and name.fullmatch(path.name)]


def _finished_episode(path: Path, job: EpisodeJob, config_hash: str, policy_version: str) -> EpisodeMeta | None:
    """An episode left by an earlier, killed run: reused only if complete and made by this job,
    these params and this controller."""
    if not path.is_file():
        return None
    try:
        meta = read_episode(path).meta
    except CorruptEpisodeError:
        path.unlink()
        return None
    if (meta.config_hash, meta.policy_version, meta.task, meta.init_state_id) != \
            (config_hash, policy_version, job.task, job.init_state_id):
        path.unlink()
        return None
    return meta


def collect(
    jobs: Sequence[EpisodeJob],
    spec: ControllerSpec,
    settings: CollectSettings,
    staging: Path,
    workers: int,
    on_episode: Callable[[EpisodeMeta], None] | None = None,
    desc: str = "collect",
    backend: RayBackend | None = None,
) -> list[EpisodeMeta]:
    """Collect every job not already finished in ``staging`` in ``workers`` local processes, or as
    Ray tasks (``backend``); returns the metas of all jobs. The progress bar (``desc``) counts
    episodes and shows successes, simulator steps/s and its ETA."""
    jobs = sorted(jobs, key=lambda j: (j.task, j.init_state_id, j.attempt))  # a worker stays on one task
    done: dict[str, EpisodeMeta] = {}
    for job in jobs:
        meta = _finished_episode(staging / EPISODES_DIR / f"{job.episode_id}.mcap", job, settings.config_hash,
                                 spec.policy_version)
        if meta is not None:
            done[job.episode_id] = meta
    todo = [job for job in jobs if job.episode_id not in done]
    bar = tqdm(total=len(jobs), initial=len(done), desc=desc, unit="ep", dynamic_ncols=True)
    successes = sum(m.outcome == "success" for m in done.values())
    steps, start = 0, time.perf_counter()

    def record(meta: EpisodeMeta) -> None:
        nonlocal successes, steps
        done[meta.episode_id] = meta
        successes += meta.outcome == "success"
        steps += meta.length
        bar.set_postfix(success=f"{successes}/{len(done)}", steps_per_s=f"{steps / (time.perf_counter() - start):.1f}")
        bar.update(1)
        if on_episode is not None:
            on_episode(meta)

    try:
        if backend is not None:
            for index, result in ray_map(_ray_episode, [(spec, settings, job) for job in todo], backend):
                path = staging / EPISODES_DIR / f"{todo[index].episode_id}.mcap"
                if isinstance(result, TaskLost):
                    bar.write(f"{todo[index].episode_id}: recorded censored, its worker died "
                              f"{backend.max_retries + 1} times ({result.reason})")
                    record(_lost_episode(todo[index], spec, settings, path))
                else:
                    meta, data = result
                    write_bytes_atomic(path, data)
                    record(meta)
        elif workers == 1 or len(todo) <= 1:
            _init_worker(spec, settings, staging)
            try:
                for job in todo:
                    record(_run_job(job))
            finally:  # in this process: free the simulator and its GL context now, not at exit
                _WORKER.close()
        elif todo:
            context = mp.get_context("spawn")  # fork would copy an EGL context and torch threads
            with context.Pool(min(workers, len(todo)), _init_worker, (spec, settings, staging)) as pool:
                for meta in pool.imap_unordered(_run_job, todo):
                    record(meta)
    finally:
        bar.close()
    return [done[job.episode_id] for job in jobs]


def collect_to_artifact(
    dest: Path,
    jobs: Sequence[EpisodeJob],
    spec: ControllerSpec,
    settings: CollectSettings,
    *,
    workers: int,
    stage: str,
    round: int,
    inputs: Sequence[Artifact] = (),
    on_episode: Callable[[EpisodeMeta], None] | None = None,
    desc: str = "collect",
    backend: RayBackend | None = None,
    extra: dict | None = None,
) -> Path:
    """Collect ``jobs`` (resuming from staging) and publish ``dest`` = episodes/ + manifest.parquet;
    ``extra``: more ARTIFACT.json fields (the runtime a policy acted on)."""
    staging = staging_dir(dest, settings.config_hash, inputs)
    for dead in _dead_stagings(dest, staging):
        shutil.rmtree(dead)
    metas = collect(jobs, spec, settings, staging, workers, on_episode, desc, backend)
    rows = []
    with ArtifactWriter(dest, kind="collection", stage=stage, round=round,
                        config_hash=settings.config_hash, inputs=inputs,
                        policy_version=spec.policy_version, extra=extra) as tmp:
        (tmp / EPISODES_DIR).mkdir()
        for meta in metas:
            name = f"{EPISODES_DIR}/{meta.episode_id}.mcap"
            os.link(staging / name, tmp / name)
            rows.append(manifest_row(meta, name, sha256_file(tmp / name)))
        write_manifest(rows, tmp / MANIFEST_FILE)
    shutil.rmtree(staging)
    with suppress(OSError):  # still holds another destination's staging, or that one's run removed it
        staging.parent.rmdir()
    return dest
