"""Sidecar tables of a round: N-step advantages of every pooled step, and the chunk labels.

Conventions (sec. 3.2, stated once here and in pave_core/values.py): an episode of L steps has
r_t = -1 for t < L-1 and r_{L-1} = 0 on success or -C_fail on failure, C_fail = M_task; G_t is the
undiscounted return; y_t = G_t / (2 M_task); rbar_t = r_t / (2 M_task); with N = H = 20,
Ghat_t = sum_{j < min(N, L-t)} rbar_{t+j} + [t+N < L] V(s_{t+N}) and A_t = Ghat_t - V(s_t).
A chunk at t is eligible when all H actions lie inside the episode (t + H <= L) in one provenance
segment; censored episodes are never eligible (and are never encoded, so they have no rows).

``value``/``advantage`` are the ones critic.scoring picks; ``advantage_in_sample`` and
``advantage_cross_fit`` are both kept for the label diagnostics (pave_core/diagnostics.py).

Labels: ``positive``, ``negative`` or ``null`` train the chunk's actions under that condition;
``no_action`` trains no action (an ineligible chunk, or one a control filters out), while its anchor
still trains the predictive losses wherever its pairs are valid. Every row has one of the four: a
missing value would print as ``null`` in Polars, like the null condition.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from pave_core.targets import valid_chunk_mask
from pave_core.values import (ALWAYS_POSITIVE_SOURCES, CRITIC_RANKED_SOURCE, NEGATIVE, NO_ACTION, NULL, POSITIVE,
                              NoEligibleChunksError, episode_rewards, label_chunks, normalized_return,
                              nstep_advantages, returns_to_go)

ADVANTAGES_FILE = "advantages.parquet"
DEMO_ADVANTAGES_FILE = "demo_advantages.parquet"  # the successful demonstrations', where the critic scored them
LABELS_FILE = "labels.parquet"
DIAGNOSTICS_FILE = "diagnostics.json"  # per-task label diagnostics (pave_core/diagnostics.py)
ADVANTAGES_SCHEMA = pa.schema([
    ("episode_id", pa.string()), ("task", pa.string()), ("t", pa.int32()), ("length", pa.int32()),
    ("outcome", pa.string()), ("action_source", pa.string()), ("behaviour", pa.string()), ("task_horizon", pa.int32()),
    ("reward", pa.float64()), ("return", pa.float64()), ("target", pa.float64()), ("value", pa.float64()),
    ("value_next", pa.float64()), ("bootstrap", pa.bool_()), ("nstep_return", pa.float64()),
    ("advantage", pa.float64()), ("eligible", pa.bool_()), ("value_in_sample", pa.float64()),
    ("value_cross_fit", pa.float64()), ("advantage_in_sample", pa.float64()), ("advantage_cross_fit", pa.float64()),
])
LABELS_SCHEMA = pa.schema([
    ("episode_id", pa.string()), ("task", pa.string()), ("t", pa.int32()), ("advantage", pa.float64()),
    ("label", pa.string()), ("source", pa.string()),
])
LABELS = (POSITIVE, NEGATIVE, NULL, NO_ACTION)
_LABEL_SOURCE = {"policy": "critic", "correction": "correction", "expert": "expert"}


class NonFiniteValueError(ValueError):
    """The critic produced a NaN or infinite value; nothing is labelled from it."""


def _episode_slices(episode_ids: list[str]) -> list[tuple[int, int]]:
    """Contiguous (start, stop) row ranges of each episode (frames are written episode by episode)."""
    if not episode_ids:
        return []
    bounds = [0] + [i for i in range(1, len(episode_ids)) if episode_ids[i] != episode_ids[i - 1]]
    return list(zip(bounds, bounds[1:] + [len(episode_ids)]))


def advantage_table(frames: pa.Table, values: dict[str, np.ndarray], task_horizon: dict[str, int], n_step: int,
                    chunk: int, scoring: str = "in_sample") -> pa.Table:
    """One row per pooled anchor with returns, critic values, N-step returns and advantages.

    ``values`` holds V(s_t) of every anchor scored ``"in_sample"`` and ``"cross_fit"``;
    ``scoring`` names the one the ``value``, ``nstep_return`` and ``advantage`` columns use."""
    for name, scored in values.items():
        if not np.all(np.isfinite(scored)):
            bad = frames["episode_id"][int(np.flatnonzero(~np.isfinite(scored))[0])]
            raise NonFiniteValueError(f"critic value ({name}) is not finite for episode {bad}")
    ids = frames["episode_id"].to_pylist()
    all_t, all_segments = frames["t"].to_numpy(), frames["segment"].to_numpy()
    sources = frames["action_source"].to_pylist()
    columns: dict[str, list] = {name: [] for name in ADVANTAGES_SCHEMA.names}
    for start, stop in _episode_slices(ids):
        row = frames.slice(start, 1).to_pylist()[0]
        length, horizon = row["length"], task_horizon[row["task"]]
        if not np.array_equal(all_t[start:stop], np.arange(length)):
            raise ValueError(f"episode {row['episode_id']}: frames are not its anchors 0..{length - 1}")
        rewards = episode_rewards(length, row["outcome"] == "success", horizon)
        returns = returns_to_go(rewards)
        nstep = {name: nstep_advantages(rewards, scored[start:stop], horizon, n_step)
                 for name, scored in values.items()}
        chosen = nstep[scoring]
        segments = all_segments[start:stop]
        eligible = valid_chunk_mask(segments, chunk, censored=row["outcome"] == "censored")
        columns["episode_id"] += [row["episode_id"]] * length
        columns["task"] += [row["task"]] * length
        columns["t"] += list(range(length))
        columns["length"] += [length] * length
        columns["outcome"] += [row["outcome"]] * length
        columns["action_source"] += sources[start:stop]
        columns["behaviour"] += [row.get("behaviour")] * length  # frames of features made before it: None
        columns["task_horizon"] += [horizon] * length
        columns["reward"] += rewards.tolist()
        columns["return"] += returns.tolist()
        columns["target"] += normalized_return(returns, horizon).tolist()
        columns["value"] += chosen["value"].tolist()
        columns["value_next"] += [None if np.isnan(v) else float(v) for v in chosen["value_next"]]
        columns["bootstrap"] += chosen["bootstrap"].tolist()
        columns["nstep_return"] += chosen["nstep_return"].tolist()
        columns["advantage"] += chosen["advantage"].tolist()
        columns["eligible"] += eligible.tolist()
        for name in ("in_sample", "cross_fit"):
            columns[f"value_{name}"] += nstep[name]["value"].tolist()
            columns[f"advantage_{name}"] += nstep[name]["advantage"].tolist()
    return pa.table(columns, schema=ADVANTAGES_SCHEMA)


def label_table(advantages: pa.Table, top_fraction: float, demo_rows: pa.Table | None = None,
                mode: str = "critic", rank_without_variance: bool = False,
                demo_label: str | None = None, demo_advantages: pa.Table | None = None) -> tuple[pa.Table, list[str]]:
    """Labels of the pool's chunks, then of the expert demonstrations (see the module docstring for
    what each label trains). ``mode``:

    - ``critic`` (the paper): per task, the top ``top_fraction`` of eligible policy chunks by
      advantage positive, the rest negative; corrections and demonstrations positive. A task whose
      pooled episodes all had one outcome has nothing to rank: its policy chunks get ``null`` and a
      warning, unless ``rank_without_variance``. A task without an eligible chunk: no_action, warning.
    - ``unlabelled`` (Table 8's unlabelled multi-round BC): the same chunks, every one ``null``.
    - ``success_filtered`` (BC on demos and successful rollouts): eligible chunks of successful
      episodes and corrections ``null``, of failed episodes ``no_action``; demos ``null``.
    - ``oracle`` (the ceiling of any critic): eligible policy chunks of successful episodes
      positive, of failed ones negative; corrections and demonstrations positive.
    - ``oracle_strategy`` (the known answer of the choices regime): eligible policy chunks of
      episodes that followed the direct strategy (``behaviour``) positive, of any other negative;
      demonstrations by their scripted strategy likewise; corrections (the direct expert) positive.

    ``demo_label`` overrides the demonstrations' label of the mode (``positive`` or ``null``), or
    (``critic``, mode ``critic`` only) ranks each eligible demonstration chunk of ``demo_advantages``
    against its task's rollouts: positive where its advantage reaches the lowest positive rollout
    chunk's, negative below; a chunk without an advantage (its last H - 1 steps, or a task whose
    rollouts were not ranked) stays positive, as the paper labels demonstrations.
    """
    if demo_label == "critic" and (mode != "critic" or demo_advantages is None):
        raise ValueError("demo_label 'critic' needs mode 'critic' and the demonstrations' advantages")
    tasks = np.asarray(advantages["task"].to_pylist())
    advantage = advantages["advantage"].to_numpy()
    eligible = advantages["eligible"].to_numpy(zero_copy_only=False)
    source = np.asarray(advantages["action_source"].to_pylist())
    success = np.asarray(advantages["outcome"].to_pylist()) == "success"
    episode = np.asarray(advantages["episode_id"].to_pylist())
    labels = np.full(len(tasks), NO_ACTION, dtype=object)
    warnings = []
    policy = eligible & (source == CRITIC_RANKED_SOURCE)
    corrections = np.isin(source, ALWAYS_POSITIVE_SOURCES)
    if mode == "critic":
        for task in sorted(set(tasks)):
            rows = tasks == task
            outcomes = {bool(s) for s in success[rows & (source == CRITIC_RANKED_SOURCE)]}
            if len(outcomes) == 1 and not rank_without_variance:
                n = len(set(episode[rows]))
                warnings.append(f"task {task!r}: every one of its {n} pooled episodes "
                                f"{'succeeded' if outcomes == {True} else 'failed'}, so its chunks have nothing "
                                "to rank (critic targets depend on t alone): trained under null "
                                "(relabel.label_without_outcome_variance=true ranks them anyway)")
                labels[rows & policy] = NULL
                labels[rows & corrections] = POSITIVE
                continue
            try:
                labels[rows] = label_chunks(tasks[rows], advantage[rows], eligible[rows], source[rows], top_fraction)
            except NoEligibleChunksError as err:
                warnings.append(f"{err}: its {int(rows.sum())} pooled steps train no action ({NO_ACTION})")
                labels[rows & corrections] = POSITIVE
    elif mode == "unlabelled":
        labels[policy | corrections] = NULL
    elif mode == "success_filtered":
        labels[(policy & success) | corrections] = NULL
    elif mode == "oracle":
        labels[policy] = np.where(success[policy], POSITIVE, NEGATIVE)
        labels[corrections] = POSITIVE
    elif mode == "oracle_strategy":
        direct = np.asarray(advantages["behaviour"].to_pylist()) == "direct"
        labels[policy] = np.where(direct[policy], POSITIVE, NEGATIVE)
        labels[corrections] = POSITIVE
    else:
        raise ValueError(f"unknown relabel mode {mode!r}")
    table = pa.table({
        "episode_id": advantages["episode_id"], "task": advantages["task"], "t": advantages["t"],
        "advantage": advantages["advantage"], "label": pa.array(labels.tolist(), pa.string()),
        "source": pa.array([_LABEL_SOURCE[s] for s in source], pa.string())}, schema=LABELS_SCHEMA)
    if demo_rows is not None and demo_rows.num_rows:
        if demo_label == "critic":
            ranked = policy & (labels == POSITIVE)
            lowest_positive = {task: float(advantage[ranked & (tasks == task)].min())
                               for task in set(tasks[ranked].tolist())}
            demo_labels = _demo_labels_by_advantage(demo_rows, demo_advantages, lowest_positive)
            if unranked := sorted(set(demo_rows["task"].to_pylist()) - set(lowest_positive)):
                warnings.append(f"no positive rollout chunk of {', '.join(unranked)} to rank its demonstrations "
                                "against: they stay positive")
        elif demo_label is not None:
            demo_labels = [demo_label] * demo_rows.num_rows
        elif mode == "oracle_strategy":
            demo_labels = [POSITIVE if s == "direct" else NEGATIVE for s in demo_rows["strategy"].to_pylist()]
        else:
            demo_labels = [NULL if mode in ("unlabelled", "success_filtered") else POSITIVE] * demo_rows.num_rows
        experts = pa.table({
            "episode_id": demo_rows["episode_id"], "task": demo_rows["task"], "t": demo_rows["t"],
            "advantage": pa.nulls(demo_rows.num_rows, pa.float64()),
            "label": pa.array(demo_labels, pa.string()),
            "source": pa.array(["expert"] * demo_rows.num_rows, pa.string())}, schema=LABELS_SCHEMA)
        table = pa.concat_tables([table, experts])
    return table, warnings


def _demo_labels_by_advantage(demo_rows: pa.Table, demo_advantages: pa.Table,
                              lowest_positive: dict[str, float]) -> list[str]:
    """Each demonstration row's label against its task's lowest positive rollout advantage."""
    scored = {(e, t): (a, ok) for e, t, a, ok in zip(
        demo_advantages["episode_id"].to_pylist(), demo_advantages["t"].to_pylist(),
        demo_advantages["advantage"].to_pylist(), demo_advantages["eligible"].to_pylist())}
    labels = []
    for episode, t, task in zip(demo_rows["episode_id"].to_pylist(), demo_rows["t"].to_pylist(),
                                demo_rows["task"].to_pylist()):
        if (episode, t) not in scored:
            raise ValueError(f"demonstration {episode} t={t}: no advantage (was the critic's scoring of an older set?)")
        value, eligible = scored[episode, t]
        ranked = eligible and task in lowest_positive
        labels.append(NEGATIVE if ranked and value < lowest_positive[task] else POSITIVE)
    return labels


def anchor_labels(labels: pa.Table) -> dict[tuple[str, int], str]:
    """(episode_id, t) -> label of a labels.parquet table. A value outside LABELS is refused, naming
    its anchor: a missing one too (labels written before no_action was a label have them)."""
    label_of = dict(zip(zip(labels["episode_id"].to_pylist(), labels["t"].to_pylist()), labels["label"].to_pylist()))
    unknown = next(((anchor, label) for anchor, label in label_of.items() if label not in LABELS), None)
    if unknown is not None:
        (episode, t), label = unknown
        raise ValueError(f"episode {episode} t={t}: label {label!r} is none of {', '.join(LABELS)}")
    return label_of
