"""The GPU checks of issue #24 as one JSON file (run by scripts/device-check.sh; docs/scale-out.md).

1. paper_preset_train: the paper preset (1.29B online parameters) at random init on CUDA, one
   forward + backward + AdamW step at batch 2 and 8 in bf16: step time and peak memory.
2. tiny_actor_updates: the tiny default actor's updates/s (batch 32, cached features of a small
   synthetic set) on one CPU thread and on CUDA, in the same run, and their ratio.
3. act_latency: batch-1 ``Policy.act`` (two views, 20-step chunk, 4 flow steps) of the paper preset
   and the tiny default, p50/p95 with CUDA synchronisation (the paper's Table 5: 62.2 ms p50).
4. paper_preset_vjepa2_1: the paper preset with the paper's own encoder, V-JEPA 2.1 ViT-L/16
   (pave_core/models/encoders/vjepa2_1.py): its counts, a bf16 update at batch 2, act latency.

Imports torch, transformers, peft, safetensors, numpy, pydantic and the model code only (no
simulator, DVC, MCAP or pyarrow): the GPU image has no more. Without CUDA, the CPU parts run and
each CUDA part says why it did not. Every part runs under a share of ``--budget-s`` and the JSON
is rewritten after each, so a timeout keeps what was measured.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import torch

from pave_core.distributed import SINGLE
from pave_core.models.actor import WorldActionActor, parameter_counts
from pave_core.models.config import ActorConfig, encoder_preset
from pave_core.models.tokenizer import build_word_tokenizer, tokenize_prompts
from pave_core.normalizer import Normalizer
from pave_core.policy import Policy
from pave_core.runtime import Runtime
from pave_core.train.step import actor_loss_module, actor_update

INSTRUCTION = "lift the red cube"


def synthetic_batch(config: ActorConfig, tokenizer, batch: int, generator: torch.Generator) -> dict:
    """A batch as the training loop builds it from cached features (random tokens and targets)."""
    n_v, d_v, k = config.encoder.num_visual_tokens, config.encoder.hidden_size, config.num_horizons
    ids, mask = tokenize_prompts(tokenizer, [INSTRUCTION] * batch, ["positive"] * batch)
    return {"current_tokens": torch.randn(batch, n_v, d_v, generator=generator), "prompt_ids": ids, "prompt_mask": mask,
            "actions": torch.randn(batch, config.chunk_size, config.action_dim, generator=generator).clamp(-1, 1),
            "action_mask": torch.ones(batch, config.chunk_size), "proprio": torch.randn(batch, config.proprio_dim),
            "local_targets": torch.randn(batch, n_v, d_v, generator=generator), "local_mask": torch.ones(batch),
            "mh_targets": torch.randn(batch, k, n_v, d_v, generator=generator), "mh_mask": torch.ones(batch, k)}


def build(config: ActorConfig, runtime: Runtime) -> WorldActionActor:
    """A random-init actor made directly on the device (the paper preset would take minutes on a CPU)."""
    torch.manual_seed(0)
    with runtime.device:
        return WorldActionActor(config, load_pretrained=False).to(runtime.device)


def sync(runtime: Runtime) -> None:
    if runtime.device.type == "cuda":
        torch.cuda.synchronize(runtime.device)


def time_updates(config: ActorConfig, runtime: Runtime, batch: int, updates: int, budget_s: float) -> dict:
    """Mean seconds of an update after one warm-up, stopping early at ``budget_s``; peak memory on CUDA."""
    actor = build(config, runtime).train()
    tokenizer = build_word_tokenizer([INSTRUCTION], config.backbone.vocab_size)
    parameters = actor.trainable_parameters()
    optimizer = torch.optim.AdamW(parameters, lr=1e-4)
    loss_of = actor_loss_module(actor, SINGLE, runtime)
    generator = torch.Generator().manual_seed(0)
    batches = [synthetic_batch(config, tokenizer, batch, generator) for _ in range(2)]
    if runtime.device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(runtime.device)
    actor_update(loss_of, batches[0], optimizer, parameters, runtime, SINGLE)  # warm-up (allocations, kernels)
    sync(runtime)
    start, done = time.perf_counter(), 0
    while done < updates and time.perf_counter() - start < budget_s:
        losses = actor_update(loss_of, batches[done % 2], optimizer, parameters, runtime, SINGLE)
        done += 1
    sync(runtime)
    seconds = (time.perf_counter() - start) / max(done, 1)
    result = {"batch": batch, "updates": done, "seconds_per_update": round(seconds, 5),
              "updates_per_s": round(1 / seconds, 3), "loss": round(losses["loss"].item(), 4),
              "precision": runtime.precision, "device": str(runtime.device)}
    if runtime.device.type == "cuda":
        result["peak_memory_gib"] = round(torch.cuda.max_memory_allocated(runtime.device) / 2**30, 2)
    del actor, optimizer, loss_of
    if runtime.device.type == "cuda":
        torch.cuda.empty_cache()
    return result


def act_latency(config: ActorConfig, runtime: Runtime, calls: int, budget_s: float) -> dict:
    """Batch-1 Policy.act (the deployed path: no predictor), p50/p95 in ms, synchronised per call."""
    deployed = config.model_copy(update={"lambda_local": 0.0, "lambda_mh": 0.0})
    normalizer = Normalizer(np.zeros(7, np.float32), np.ones(7, np.float32), np.zeros(9, np.float32),
                            np.ones(9, np.float32))
    policy = Policy(build(deployed, runtime), build_word_tokenizer([INSTRUCTION], config.backbone.vocab_size),
                    normalizer, "positive", 0, 0, runtime)
    side = config.encoder.crop_size
    rng = np.random.default_rng(0)
    observation = SimpleNamespace(agentview=rng.integers(0, 256, (side, side, 3), dtype=np.uint8),
                                  wrist=rng.integers(0, 256, (side, side, 3), dtype=np.uint8),
                                  proprio=np.zeros(9, np.float32))
    times = []
    start = time.perf_counter()
    for i in range(calls + 5):
        sync(runtime)
        begin = time.perf_counter()
        chunk = policy.act(observation, INSTRUCTION)
        sync(runtime)
        if i >= 5:
            times.append((time.perf_counter() - begin) * 1000)
        if time.perf_counter() - start > budget_s and len(times) >= 3:
            break
    ordered = sorted(times)
    result = {"calls": len(times), "p50_ms": round(statistics.median(ordered), 2),
              "p95_ms": round(ordered[int(0.95 * (len(ordered) - 1))], 2), "chunk": list(chunk.shape),
              "flow_steps": config.num_flow_steps, "views": 2, "image_side": side,
              "online_parameters": policy.online_parameters, "precision": runtime.precision, "device": str(runtime.device)}
    del policy
    if runtime.device.type == "cuda":
        torch.cuda.empty_cache()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/device.json"))
    parser.add_argument("--budget-s", type=float, default=540.0, help="wall time for all parts together")
    parser.add_argument("--quick", action="store_true", help="a few updates and calls (the CPU test)")
    args = parser.parse_args()
    cuda = torch.cuda.is_available()
    no_cuda = f"skipped: no CUDA device (torch {torch.__version__})"
    updates, calls = (3, 3) if args.quick else (50, 50)
    report = {"torch": torch.__version__, "python": platform.python_version(), "cuda": cuda,
              "device_name": torch.cuda.get_device_name(0) if cuda else None, "cpu_count": os.cpu_count(),
              "load_average_start": os.getloadavg()}
    deadline = time.perf_counter() + args.budget_s
    parts = {  # name -> (share of the budget, the measurement given its seconds)
        "paper_preset_train": (0.3, lambda seconds: paper_train(updates, seconds) if cuda else no_cuda),
        "tiny_actor_updates": (0.25, lambda seconds: tiny_updates(updates, seconds, cuda)),
        "act_latency": (0.3, lambda seconds: latencies(calls, seconds, cuda)),
        "paper_preset_vjepa2_1": (0.15, lambda seconds: paper_vjepa2_1(updates, calls, seconds, cuda)),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for name, (share, measure) in parts.items():
        left = deadline - time.perf_counter()
        if left <= 0:
            report[name] = "skipped: the time budget ran out"
            continue
        start = time.perf_counter()
        try:
            report[name] = measure(min(left, share * args.budget_s))
        except torch.cuda.OutOfMemoryError as err:
            report[name] = f"out of memory: {str(err).splitlines()[0]}"
        report[f"{name}_wall_s"] = round(time.perf_counter() - start, 1)
        report["load_average_end"] = os.getloadavg()
        args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))


def paper_train(updates: int, budget_s: float) -> dict:
    """The paper preset's bf16 update at batch 2 and 8 on CUDA, with its parameter counts."""
    with torch.device("meta"):
        counts = parameter_counts(WorldActionActor(ActorConfig.paper(), load_pretrained=False))
    return {"online_parameters": counts["online"],
            **{f"batch_{b}": time_updates(ActorConfig.paper(), Runtime.of("cuda", "bf16"), b, min(updates, 10),
                                          budget_s / 2) for b in (2, 8)}}


def paper_vjepa2_1(updates: int, calls: int, budget_s: float, cuda: bool) -> dict:
    """The paper preset with the paper's own encoder, V-JEPA 2.1 ViT-L/16 (model.encoder=vjepa2_1):
    its parameter counts and, on CUDA, a bf16 update at batch 2 and batch-1 act latency."""
    config = ActorConfig.paper().model_copy(update={"encoder": encoder_preset("paper", "vjepa2_1")})
    with torch.device("meta"):
        counts = parameter_counts(WorldActionActor(config, load_pretrained=False))
    result = {"encoder_parameters": counts["encoder"], "online_parameters": counts["online"]}
    if not cuda:
        return {**result, "cuda": f"skipped: no CUDA device (torch {torch.__version__})"}
    return {**result, "batch_2": time_updates(config, Runtime.of("cuda", "bf16"), 2, min(updates, 10), budget_s / 2),
            "act_cuda_bf16": act_latency(config, Runtime.of("cuda", "bf16"), calls, budget_s / 2)}


def latencies(calls: int, budget_s: float, cuda: bool) -> dict:
    """Batch-1 act of the tiny default on the CPU and, with CUDA, of both presets there."""
    result = {"tiny_cpu_fp32": act_latency(ActorConfig.tiny(), Runtime.of("cpu"), calls, budget_s / 4)}
    if not cuda:
        return {**result, "cuda": f"skipped: no CUDA device (torch {torch.__version__})"}
    for name, config, precision in (("tiny_cuda_fp32", ActorConfig.tiny(), "fp32"),
                                    ("paper_cuda_bf16", ActorConfig.paper(), "bf16"),
                                    ("paper_cuda_fp32", ActorConfig.paper(), "fp32")):
        result[name] = act_latency(config, Runtime.of("cuda", precision), calls, budget_s / 4)
    return result


def tiny_updates(updates: int, budget_s: float, cuda: bool) -> dict:
    """The tiny default actor's updates/s on one CPU thread and on CUDA, and the ratio."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    cpu = time_updates(ActorConfig.tiny(), Runtime.of("cpu"), 32, updates, budget_s / 2)
    torch.set_num_threads(threads)
    if not cuda:
        return {"cpu_1_thread": cpu, "cuda": f"skipped: no CUDA device (torch {torch.__version__})"}
    gpu = time_updates(ActorConfig.tiny(), Runtime.of("cuda"), 32, updates * 10, budget_s / 2)
    return {"cpu_1_thread": cpu, "cuda": gpu, "cuda_over_cpu": round(gpu["updates_per_s"] / cpu["updates_per_s"], 2)}


if __name__ == "__main__":
    main()
