"""Success and behaviour statistics of an evaluation collection (read from its manifest, never typed in)."""

from __future__ import annotations

import polars as pl

from pave_core.sim.behaviour import BEHAVIOURS


def success_metrics(manifest: pl.DataFrame) -> dict:
    """Per task: success rate within the task's horizon, episode count, mean length, censored count,
    the mean steps to success (what the paper's reward pays for, -1 per step; None without a
    success) and, where the task's episodes are classified (pave_core/sim/behaviour.py), the share
    of episodes that followed each strategy and each strategy's success rate; the macro average of
    the success rates."""
    per_task = (manifest.group_by("task").agg(
        episodes=pl.len(), success_rate=(pl.col("outcome") == "success").mean(),
        mean_length=pl.col("length").mean(), censored=(pl.col("outcome") == "censored").sum(),
        steps_to_success=pl.col("length").filter(pl.col("outcome") == "success").mean())
        .sort("task"))
    rows = per_task.to_dicts()
    metrics = {
        "success_rate": {r["task"]: round(r["success_rate"], 4) for r in rows},
        "episodes": {r["task"]: r["episodes"] for r in rows},
        "mean_length": {r["task"]: round(r["mean_length"], 2) for r in rows},
        "mean_steps_to_success": {r["task"]: None if r["steps_to_success"] is None else round(r["steps_to_success"], 2)
                                  for r in rows},
        "censored": {r["task"]: r["censored"] for r in rows},
        "mean_success_rate": round(per_task["success_rate"].mean(), 4),
    }
    classified = manifest.filter(pl.col("behaviour").is_not_null())
    if classified.height:
        shares, success = {}, {}
        for task, episodes in sorted(classified.group_by("task"), key=lambda group: group[0][0]):
            counts = dict(episodes.group_by("behaviour").agg(
                n=pl.len(), won=(pl.col("outcome") == "success").sum()).select("behaviour", pl.struct("n", "won"))
                .iter_rows())
            shares[task[0]] = {b: round(counts[b]["n"] / episodes.height, 4) if b in counts else 0.0 for b in BEHAVIOURS}
            success[task[0]] = {b: round(counts[b]["won"] / counts[b]["n"], 4) if b in counts else None
                                for b in BEHAVIOURS}
        metrics["behaviour_share"], metrics["behaviour_success_rate"] = shares, success
    return metrics
