"""Success statistics of an evaluation collection (read from its manifest, never typed in)."""

from __future__ import annotations

import polars as pl


def success_metrics(manifest: pl.DataFrame) -> dict:
    """Per-task success rate, episode count and mean length, and their macro average."""
    per_task = (manifest.group_by("task").agg(
        episodes=pl.len(), success_rate=(pl.col("outcome") == "success").mean(),
        mean_length=pl.col("length").mean(), censored=(pl.col("outcome") == "censored").sum())
        .sort("task"))
    rows = per_task.to_dicts()
    return {
        "success_rate": {r["task"]: round(r["success_rate"], 4) for r in rows},
        "episodes": {r["task"]: r["episodes"] for r in rows},
        "mean_length": {r["task"]: round(r["mean_length"], 2) for r in rows},
        "censored": {r["task"]: r["censored"] for r in rows},
        "mean_success_rate": round(per_task["success_rate"].mean(), 4),
    }
