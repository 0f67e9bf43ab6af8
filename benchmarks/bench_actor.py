"""Benchmark the CPU-default actor: online latency, what the auxiliary branches cost online,
training throughput with cached features versus encoding in the loop, and a linear probe of the
frozen features. Writes JSON (default benchmarks/results/actor.json).

- latency: ``load_policy(...).act`` at batch 1 (4 Euler steps, backbone once), p50/p95 over
  ``--calls`` calls after warm-up, for an actor trained with lambda_local = lambda_MH = 0.5 and one
  with both 0, in alternating blocks of 10 calls so machine noise hits both alike. Their ratio is
  the online cost of the auxiliary branches (the predictors are never loaded, so it should be
  ~1.0), also given as the median over block pairs of the two blocks' median ratio, which slow
  drift of the machine leaves alone.
- parameters: online and offline-only counts (the paper's Table 5 columns).
- training throughput: optimizer steps/s of eq. 12 at the default batch with cached features
  (what the actor stage does) versus running the frozen encoder on the raw frames in every step
  (E(o_t) and the 5 paired targets), same run; and cached-feature steps/s on one torch thread
  versus one per core (``actor.threads``), in alternating blocks.
- probe: ridge regression of the object position from the frozen tokens of expert frames on the
  dev split (train/test split by episode), R^2 on held-out episodes.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np
import torch

from pave_core.efficiency import latency_summary
from pave_core.features import build_encoder
from pave_core.models.actor import WorldActionActor, parameter_counts, save_actor
from pave_core.models.config import ActorConfig
from pave_core.models.tokenizer import tokenize_prompts
from pave_core.normalizer import NORMALIZER_FILE, Normalizer
from pave_core.policy import load_policy
from pave_core.train.actor import make_tokenizer

from probing import expert_frames, ridge_probe
from results_file import write_results


class _Observation:
    def __init__(self, rng: np.random.Generator, size: int) -> None:
        self.agentview = rng.integers(0, 256, (size, size, 3), dtype=np.uint8)
        self.wrist = rng.integers(0, 256, (size, size, 3), dtype=np.uint8)
        self.proprio = rng.normal(size=9).astype(np.float32)


def _saved_actor(config: ActorConfig, directory: Path) -> Path:
    torch.manual_seed(0)
    actor = WorldActionActor(config, load_pretrained=False)
    with torch.no_grad():  # an untrained DiT outputs zeros; give it weights like a trained one
        for p in actor.action_expert.parameters():
            p.add_(torch.randn_like(p) * 0.02)
    save_actor(actor, directory)
    make_tokenizer(config).save_pretrained(str(directory))
    Normalizer(np.zeros(7), np.ones(7), np.zeros(9), np.ones(9)).save(directory / NORMALIZER_FILE)
    return directory


_BLOCK = 10


def latency(calls: int, warmup: int) -> dict:
    config = ActorConfig.tiny()
    with tempfile.TemporaryDirectory() as tmp:
        full = load_policy(_saved_actor(config, Path(tmp) / "full"))
        plain = load_policy(_saved_actor(config.model_copy(update={"lambda_local": 0.0, "lambda_mh": 0.0}),
                                         Path(tmp) / "plain"))
        with_aux_counts = parameter_counts(WorldActionActor(config, load_pretrained=False))
    observation = _Observation(np.random.default_rng(0), config.encoder.crop_size)
    times: dict[str, list[float]] = {"full": [], "plain": []}
    block_ratios = []
    # Blocks of calls to one policy, alternating which goes first: machine noise hits both alike,
    # while each block runs warm as a deployed policy does (switching every call adds cache misses).
    pair = (("full", full), ("plain", plain))
    for block in range((warmup + calls) // _BLOCK):
        for name, policy in pair if block % 2 == 0 else pair[::-1]:
            for _ in range(_BLOCK):
                start = time.perf_counter()
                policy.act(observation, "lift the red cube")
                if block * _BLOCK >= warmup:
                    times[name].append((time.perf_counter() - start) * 1000)
        if block * _BLOCK >= warmup:  # the two blocks just run saw the same minute of the machine
            block_ratios.append(statistics.median(times["full"][-_BLOCK:]) / statistics.median(times["plain"][-_BLOCK:]))

    return {
        "calls": calls, "threads": torch.get_num_threads(),
        "actor_lambda_0.5": latency_summary(times["full"]), "actor_lambda_0": latency_summary(times["plain"]),
        "p50_ratio_aux_over_plain": round(statistics.median(times["full"]) / statistics.median(times["plain"]), 4),
        "paired_block_ratio_aux_over_plain": round(statistics.median(block_ratios), 4),
        "online_parameters": {"lambda_0.5": full.online_parameters, "lambda_0": plain.online_parameters},
        "offline_only_parameters": {"lambda_0.5": full.offline_only_parameters,
                                    "lambda_0": plain.offline_only_parameters},
        "parameter_breakdown": with_aux_counts,
    }


def training_throughput(steps: int, batch_size: int) -> dict:
    config = ActorConfig.tiny()
    torch.manual_seed(0)
    actor = WorldActionActor(config, load_pretrained=False).train()
    tokenizer = make_tokenizer(config)
    optimizer = torch.optim.AdamW(actor.trainable_parameters(), lr=1e-4)
    size, n_v, d_v, k = config.encoder.crop_size, config.encoder.num_visual_tokens, config.encoder.hidden_size, config.num_horizons
    ids, mask = tokenize_prompts(tokenizer, ["lift the red cube"] * batch_size, ["positive"] * batch_size)
    images = torch.randint(0, 256, (batch_size, size, size, 3), dtype=torch.uint8)

    def batch(encode: bool) -> dict:
        if encode:  # what training would pay without the encode stage's cache
            views = (images, images)
            current = actor.encoder.encode_current(*views)
            local = actor.encoder.encode_pair(views, views)
            mh = torch.stack([actor.encoder.encode_pair(views, views) for _ in range(k)], dim=1)
        else:
            current, local, mh = torch.randn(batch_size, n_v, d_v), torch.randn(batch_size, n_v, d_v), \
                torch.randn(batch_size, k, n_v, d_v)
        return {"current_tokens": current, "prompt_ids": ids, "prompt_mask": mask,
                "actions": torch.randn(batch_size, 20, 7), "action_mask": torch.ones(batch_size, 20),
                "proprio": torch.randn(batch_size, 9), "local_targets": local, "local_mask": torch.ones(batch_size),
                "mh_targets": mh, "mh_mask": torch.ones(batch_size, k)}

    def steps_per_s(encode: bool, count: int) -> float:
        for step in range(count + 3):
            if step == 3:
                start = time.perf_counter()
            loss = actor.forward_train(batch(encode))["loss"]
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        return count / (time.perf_counter() - start)

    rates = {name: round(steps_per_s(encode, steps), 3)
             for name, encode in (("cached_features", False), ("encoding_in_loop", True))}
    # actor.threads: cached-feature steps at 1 and at every core, in alternating blocks so machine
    # noise hits both alike; the ratio is what a free core buys an actor stage
    cores = os.cpu_count() or 1
    by_threads: dict[int, list[float]] = {1: [], cores: []}
    for block in range(6):
        for threads in (1, cores) if block % 2 == 0 else (cores, 1):
            torch.set_num_threads(threads)
            by_threads[threads].append(steps_per_s(False, max(1, steps // 3)))
    torch.set_num_threads(1)
    medians = {threads: statistics.median(r) for threads, r in by_threads.items()}
    return {"batch_size": batch_size, "steps": steps, "steps_per_s": rates,
            "speedup_cached_over_in_loop": round(rates["cached_features"] / rates["encoding_in_loop"], 3),
            "cached_steps_per_s_by_threads": {str(t): round(m, 3) for t, m in medians.items()},
            "speedup_all_cores_over_one_thread": round(medians[cores] / medians[1], 3)}


def linear_probe(episodes: int) -> dict:
    config = ActorConfig.tiny()
    encoder = build_encoder(config.encoder, init_seed=0)
    frames = expert_frames("Lift", episodes, config.encoder.crop_size)
    with torch.no_grad():
        tokens = encoder.encode_current(torch.from_numpy(frames.agentview), torch.from_numpy(frames.wrist))
    probe = ridge_probe(tokens.flatten(1).numpy(), frames.object_pos, frames.episode)
    return {"task": "Lift", "split": "dev", "episodes": episodes, "frames": len(frames.episode),
            "alpha": probe["alpha"], "r2_xyz": probe["r2"], "r2_mean": probe["r2_mean"],
            "feature_dim": probe["feature_dim"], "held_out_episodes": probe["held_out_episodes"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/actor.json"))
    parser.add_argument("--calls", type=int, default=400)
    parser.add_argument("--train-steps", type=int, default=30)
    parser.add_argument("--probe-episodes", type=int, default=40)
    args = parser.parse_args()
    torch.set_num_threads(1)
    results = {"latency": latency(args.calls, warmup=20),
               "training": training_throughput(args.train_steps, batch_size=32),
               "probe": linear_probe(args.probe_episodes),
               "loadavg": os.getloadavg()}
    write_results(args.out, results)


if __name__ == "__main__":
    main()
