"""Online efficiency of a deployed actor (the paper's Table 5): latency per chunk at batch 1,
online parameters, offline-only extras and peak memory, measured in a fresh process that does
nothing but load the policy and act, so its peak resident memory is the deployment footprint.

Beside it, the cost of classifier-free guidance (w != 1 also runs the null condition, batched with
the conditional one): the same weights under guidance, its calls interleaved with the plain ones
so the machine's drift hits both alike, and the ratio of their medians."""

from __future__ import annotations

import multiprocessing as mp
import resource
import statistics
import time
from pathlib import Path

import torch

from pave_core.policy import Policy, load_policy

# the weight timed when the evaluation runs unguided: any w other than 0 and 1 costs the same
TIMED_GUIDANCE = 2.0


def latency_summary(milliseconds: list[float]) -> dict:
    """p50 and p95 (nearest rank below) of per-call times in ms."""
    ordered = sorted(milliseconds)
    return {"p50_ms": round(statistics.median(ordered), 3),
            "p95_ms": round(ordered[int(0.95 * (len(ordered) - 1))], 3)}


def _measure(actor_dir: str, observation, instruction: str, calls: int, warmup: int, guidance: float) -> dict:
    torch.set_num_threads(1)
    policy = load_policy(actor_dir)
    guided = Policy(policy.actor, policy.tokenizer, policy.normalizer, policy.condition, 0,
                    policy.offline_only_parameters, policy.runtime, guidance)  # the same weights, no copy
    times: dict[Policy, list[float]] = {policy: [], guided: []}
    for i in range(warmup + calls):
        for timed in (policy, guided):
            start = time.perf_counter()
            timed.act(observation, instruction)
            if i >= warmup:
                times[timed].append((time.perf_counter() - start) * 1000)
    # Linux reports ru_maxrss in KiB
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    plain, with_guidance = latency_summary(times[policy]), latency_summary(times[guided])
    return {**plain, "calls": calls, "threads": 1,
            "online_parameters": policy.online_parameters,
            "offline_only_parameters": policy.offline_only_parameters,
            "peak_rss_mib": round(peak_mib, 1),
            "guided": {**with_guidance, "guidance": guidance,
                       "p50_ratio": round(with_guidance["p50_ms"] / plain["p50_ms"], 3)}}


def measure_online_efficiency(actor_dir: Path, observation, instruction: str, calls: int = 50,
                              warmup: int = 5, guidance: float = 1.0) -> dict:
    """Table 5 figures for ``actor_dir`` acting on ``observation`` (one torch thread), and the same
    under classifier-free guidance ``guidance`` (the evaluation's w; :data:`TIMED_GUIDANCE` when
    that is 0 or 1, which run one branch)."""
    timed = TIMED_GUIDANCE if guidance in (0.0, 1.0) else guidance
    with mp.get_context("spawn").Pool(1) as pool:
        return pool.apply(_measure, (str(actor_dir), observation, instruction, calls, warmup, timed))
