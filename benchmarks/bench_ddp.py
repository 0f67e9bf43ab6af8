"""Data-parallel actor training: 2 gloo processes against one at the same global batch.

The tiny default actor trains ``--updates`` updates (batch 32, one torch thread per process) on
cached features of a small synthetic set, once in one process and once over 2 ranks launched by
torchrun's launcher. Reported: the largest and mean relative difference of the logged loss per
update, updates/s of each (the training loop only, model build excluded) and their ratio, with
the load average: on a shared 2-core machine the ratio says little unless both cores are idle.

Usage: python benchmarks/bench_ddp.py --out benchmarks/results/ddp.json
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from pave_core.distributed import current_world, launch, process_group
from pave_core.features import build_encoder, save_encoder
from pave_core.models.config import ActorConfig
from pave_core.normalizer import Normalizer
from pave_core.train.actor import TrainingSet, train_actor

from results_file import write_results


def synthetic_set(config: ActorConfig, anchors: int = 256) -> TrainingSet:
    g = torch.Generator().manual_seed(0)
    n_v, d_v, k = config.encoder.num_visual_tokens, config.encoder.hidden_size, config.num_horizons
    valid = torch.rand(anchors, config.chunk_size, generator=g) > 0.1
    return TrainingSet(
        current=torch.randn(anchors, n_v, d_v, generator=g).half(), shifted=None,
        targets=torch.randn(anchors, n_v, d_v, generator=g).half(),
        chunks=torch.randn(anchors, config.chunk_size, 7, generator=g) * valid[..., None], chunk_mask=valid,
        proprio=torch.randn(anchors, 9, generator=g), local_row=torch.randint(-1, anchors, (anchors,), generator=g),
        mh_rows=torch.randint(-1, anchors, (anchors, k), generator=g), instructions=["lift the red cube"] * anchors,
        tasks=np.array(["Lift"] * anchors), conditions=["positive"] * anchors, groups=np.array(["all"] * anchors),
        episodes=np.array([f"e{i // 20}" for i in range(anchors)]),
        sample_weight=torch.full((anchors,), 1.0 / anchors),
        normalizer=Normalizer(np.zeros(7), np.ones(7), np.zeros(9), np.ones(9)))


def train(work: str, updates: int) -> None:
    """One process, or one rank: its log and seconds in work/rank<r>.json."""
    torch.set_num_threads(1)
    world = current_world()
    config = ActorConfig.tiny()
    with process_group(world, torch.device("cpu")):
        start = time.perf_counter()
        log = train_actor(config, Path(work) / "encoder.safetensors", synthetic_set(config), None, steps=updates,
                          batch_size=32, lr=3e-4, weight_decay=0.01, warmup_steps=20, label_dropout=0.3, seed=0,
                          log_every=1, world=world)
        seconds = time.perf_counter() - start
    (Path(work) / f"{world.size}-rank{world.rank}.json").write_text(json.dumps({"log": log, "seconds": seconds}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/ddp.json"))
    parser.add_argument("--updates", type=int, default=200)
    args = parser.parse_args()
    report = {"updates": args.updates, "batch_size": 32, "cpu_count": os.cpu_count(),
              "load_average_start": os.getloadavg()}
    with tempfile.TemporaryDirectory() as work:
        save_encoder(build_encoder(ActorConfig.tiny().encoder, 0), Path(work) / "encoder.safetensors")
        train(work, args.updates)
        launch(2, train, (work, args.updates))
        one, two = (json.loads((Path(work) / name).read_text()) for name in ("1-rank0.json", "2-rank0.json"))
    deviation = [abs(a["loss"] - b["loss"]) / abs(a["loss"]) for a, b in zip(one["log"], two["log"])]
    # the one-process run includes building the model; so does each rank's: their ratio is of like for like
    report.update({
        "max_relative_loss_deviation": float(f"{max(deviation):.3g}"),
        "mean_relative_loss_deviation": float(f"{np.mean(deviation):.3g}"),
        "final_loss": {"one_process": round(one["log"][-1]["loss"], 4), "two_ranks": round(two["log"][-1]["loss"], 4)},
        "updates_per_s": {"one_process": round(args.updates / one["seconds"], 2),
                          "two_ranks": round(args.updates / two["seconds"], 2)},
        "two_over_one": round(one["seconds"] / two["seconds"], 2), "load_average_end": os.getloadavg()})
    write_results(args.out, report)


if __name__ == "__main__":
    main()
