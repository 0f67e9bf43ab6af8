"""How well trained actors fit expert behaviour on episodes they never saw, per task.

Why: the 3-task base actor reaches about 45% on Lift where the same model trained on Lift alone
reaches about 73%, and more capacity or updates lower the training L_FM without closed-loop gains.
This tells apart "fits the demonstrations worse" from "fits them as well but fails in closed loop":
it scores every actor on the same scripted expert episodes of the ``dev`` split (never trained or
evaluated on), and on demonstrations it trained on, with the same flow noise for every actor.

- ``flow_loss``: eq. 3 (L_FM) with fixed noise and flow times, ``--draws`` draws per anchor, in
  the actor's normalised action units, also split over the 7 action dimensions;
- ``executed_error``: the deployed sampler (4 Euler steps, positive condition, fixed noise) against
  the expert's next ``--execute`` actions, squared error summed over the 7 action dimensions,
  de-normalised and clipped as in deployment, mean per valid step (comparable across actors
  whatever their normalisation), also per dimension.

Usage (actors trained with the same frozen encoder; the dev episodes are collected and encoded
once into ``--work``)::

    python benchmarks/bench_heldout_fit.py --actor three_task=data/r0/actor \\
        --actor lift_only=/path/to/lift/data/r0/actor --train-features data/r0/features
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np
import torch
from safetensors.torch import load_file

from pave_core.artifacts import ArtifactWriter, open_artifact
from pave_core.collect import CollectSettings, EpisodeJob, ExpertSpec, SimEnvSpec, collect_to_artifact
from pave_core.episodes.manifest import read_manifest
from pave_core.episodes.splits import init_state_ids
from pave_core.features import ENCODER_FILE, encode_collection, load_encoder, load_features, save_encoder
from pave_core.models.action_expert import flow_interpolate, sample_actions
from pave_core.models.actor import CONFIG_FILE, WEIGHTS_FILE, load_actor
from pave_core.models.config import ActorConfig
from pave_core.models.tokenizer import tokenize_prompts
from pave_core.policy import Policy, load_policy
from pave_core.sim.tasks import get_task
from pave_core.train.actor import TrainingPart, TrainingSet, build_training_set

from results_file import write_results

CONFIG_HASH = "bench-heldout-fit"


def dev_features(work: Path, tasks: list[str], episodes: int, encoder_source: Path, config: ActorConfig,
                 workers: int):
    """Scripted expert episodes on the dev split, encoded with the encoder of ``encoder_source``."""
    work = work / f"{'-'.join(tasks)}-{episodes}"
    collection_dir, features_dir = work / "collection", work / "features"
    if not collection_dir.exists():
        jobs = [EpisodeJob(task, state, "dev", 0) for task in tasks for state in init_state_ids("dev", episodes)]
        settings = CollectSettings(env=SimEnvSpec(config.encoder.crop_size), config_hash=CONFIG_HASH,
                                   horizons={task: get_task(task).horizon for task in tasks})
        collect_to_artifact(collection_dir, jobs, ExpertSpec(), settings, workers=workers, stage="collect", round=0)
    collection = open_artifact(collection_dir, kind="collection")
    if not features_dir.exists():
        encoder = load_encoder(config.encoder, encoder_source)
        with ArtifactWriter(features_dir, kind="features", stage="encode", round=0, config_hash=CONFIG_HASH,
                            inputs=[collection], policy_version="expert") as tmp:
            encode_collection(collection, list(read_manifest(collection, "dev").iter_rows(named=True)), encoder,
                              tmp, local_offset=config.local_offset, fractions=config.horizon_fractions,
                              batch_size=128)
    return load_features(open_artifact(features_dir, kind="features"))


def _episodes_per_task(features, tasks: list[str], limit: int):
    """Keep the first ``limit`` episodes of each of ``tasks`` (a training-set sample of dev's size)."""
    frames = features.frames
    kept: dict[str, list[str]] = {}
    for episode, task in sorted(set(zip(frames["episode_id"].to_pylist(), frames["task"].to_pylist()))):
        kept.setdefault(task, [])
        if task in tasks and len(kept[task]) < limit:
            kept[task].append(episode)
    wanted = {e for episodes in kept.values() for e in episodes}
    return lambda frame: "positive" if frame["episode_id"] in wanted else None


@torch.no_grad()
def score(policy: Policy, data: TrainingSet, tasks: np.ndarray, draws: int, execute: int, seed: int) -> dict:
    actor = policy.actor
    std, mean = torch.from_numpy(data.normalizer.action_std).float(), torch.from_numpy(data.normalizer.action_mean).float()
    generator = torch.Generator().manual_seed(seed)
    count, _, action_dim = data.chunks.shape
    flow = torch.zeros(count, action_dim)
    executed = torch.zeros(count, action_dim)
    batch = 256
    for start in range(0, count, batch):
        idx = torch.arange(start, min(start + batch, count))
        ids, mask = tokenize_prompts(policy.tokenizer, [data.instructions[i] for i in idx.tolist()],
                                     ["positive"] * len(idx))
        _, placeholders = actor.backbone(actor._visual_input(data.current[idx].float()), ids, mask)
        actions, action_mask, proprio = data.chunks[idx], data.chunk_mask[idx].float(), data.proprio[idx]
        for _ in range(draws):
            noise = torch.randn(actions.shape, generator=generator)
            tau = torch.rand(len(idx), generator=generator)
            x_tau, velocity = flow_interpolate(actions, noise, tau)
            per_dim = (actor.action_expert(x_tau, tau, placeholders, proprio) - velocity).pow(2)
            flow[idx] += (per_dim * action_mask[..., None]).sum(1) / action_mask.sum(1, keepdim=True).clamp(min=1) / draws
        noise = torch.randn(actions.shape, generator=generator)
        chunk = sample_actions(actor.action_expert, placeholders, proprio, actor.config.num_flow_steps, noise)
        predicted = (chunk * std + mean).clamp(-1, 1)[:, :execute]
        expert = (actions * std + mean)[:, :execute]
        valid = action_mask[:, :execute]
        executed[idx] = ((predicted - expert).pow(2) * valid[..., None]).sum(1) / valid.sum(1, keepdim=True).clamp(min=1)
    of = lambda task: torch.from_numpy(tasks == task)  # noqa: E731
    return {task: {"anchors": int((tasks == task).sum()),
                   "flow_loss": round(float(flow[of(task)].sum(1).mean()), 4),
                   "flow_loss_per_dim": [round(float(v), 4) for v in flow[of(task)].mean(0)],
                   "executed_error": round(float(executed[of(task)].sum(1).mean()), 4),
                   "executed_error_per_dim": [round(float(v), 4) for v in executed[of(task)].mean(0)]}
            for task in sorted(set(tasks.tolist()))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--actor", action="append", required=True, metavar="NAME=DIR",
                        help="an actor artifact directory, named; repeat to compare")
    parser.add_argument("--train-features", type=Path, help="a features artifact the actors trained on (optional)")
    parser.add_argument("--tasks", nargs="+", default=["Lift", "Stack", "PickPlaceCan"])
    parser.add_argument("--episodes", type=int, default=20, help="dev episodes per task (and training sample)")
    parser.add_argument("--draws", type=int, default=4)
    parser.add_argument("--execute", type=int, default=8, help="actions executed per chunk (evaluate.execute_steps)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--work", type=Path, default=Path("benchmarks/results/heldout_fit"))
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/heldout_fit.json"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    actors = dict(item.split("=", 1) for item in args.actor)
    first = Path(next(iter(actors.values())))
    config = ActorConfig.model_validate_json((first / CONFIG_FILE).read_text())
    encoder_file = args.work / ENCODER_FILE
    if not encoder_file.exists():  # the frozen encoder, as the first actor deploys it
        args.work.mkdir(parents=True, exist_ok=True)
        save_encoder(load_actor(first).encoder, encoder_file)
    reference = load_file(encoder_file)
    for name, directory in actors.items():
        weights = load_file(Path(directory) / WEIGHTS_FILE)
        if any(not torch.equal(weights[f"encoder.{k}"], v) for k, v in reference.items()):
            raise SystemExit(f"actor {name} ({directory}) has another frozen encoder than {encoder_file}")
    sets = {"dev": dev_features(args.work, args.tasks, args.episodes, encoder_file, config, args.workers)}
    if args.train_features:
        sets["train"] = load_features(open_artifact(args.train_features, kind="features"))
    parts, tasks = {}, {}  # which anchors are scored, the same for every actor
    for set_name, features in sets.items():
        parts[set_name] = TrainingPart(features, _episodes_per_task(features, args.tasks, args.episodes))
        keep = np.array([parts[set_name].condition_of(row) is not None for row in features.frames.to_pylist()])
        tasks[set_name] = np.asarray(features.frames["task"].to_pylist())[keep]
    results = {"episodes_per_task": args.episodes, "draws": args.draws, "execute": args.execute, "actors": {}}
    for name, directory in actors.items():
        policy = load_policy(directory)
        results["actors"][name] = {"dir": str(directory)}
        for set_name, part in parts.items():
            data = build_training_set([part], config.horizon_fractions, config.chunk_size, policy.normalizer)
            results["actors"][name][set_name] = score(policy, data, tasks[set_name], args.draws, args.execute,
                                                      args.seed)
            print(name, set_name, json.dumps(results["actors"][name][set_name]), flush=True)
    write_results(args.out, results)


if __name__ == "__main__":
    main()
