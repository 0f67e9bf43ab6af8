"""Online efficiency of a deployed actor (the paper's Table 5): latency per chunk at batch 1,
online parameters, offline-only extras and peak memory, measured in a fresh process that does
nothing but load the policy and act, so its peak resident memory is the deployment footprint."""

from __future__ import annotations

import multiprocessing as mp
import resource
import statistics
import time
from pathlib import Path

import torch

from pave_core.policy import load_policy


def latency_summary(milliseconds: list[float]) -> dict:
    """p50 and p95 (nearest rank below) of per-call times in ms."""
    ordered = sorted(milliseconds)
    return {"p50_ms": round(statistics.median(ordered), 3),
            "p95_ms": round(ordered[int(0.95 * (len(ordered) - 1))], 3)}


def _measure(actor_dir: str, observation, instruction: str, calls: int, warmup: int) -> dict:
    torch.set_num_threads(1)
    policy = load_policy(actor_dir)
    times = []
    for i in range(warmup + calls):
        start = time.perf_counter()
        policy.act(observation, instruction)
        if i >= warmup:
            times.append((time.perf_counter() - start) * 1000)
    # Linux reports ru_maxrss in KiB
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {**latency_summary(times), "calls": calls, "threads": 1,
            "online_parameters": policy.online_parameters,
            "offline_only_parameters": policy.offline_only_parameters,
            "peak_rss_mib": round(peak_mib, 1)}


def measure_online_efficiency(actor_dir: Path, observation, instruction: str, calls: int = 50,
                              warmup: int = 5) -> dict:
    """Table 5 figures for ``actor_dir`` acting on ``observation`` (one torch thread)."""
    with mp.get_context("spawn").Pool(1) as pool:
        return pool.apply(_measure, (str(actor_dir), observation, instruction, calls, warmup))
