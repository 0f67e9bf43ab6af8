"""Actor training on cached frozen features (paper eq. 12), read top to bottom.

1. ``build_training_set``: every anchor (episode, t) with its normalised 20-step action chunk and
   per-step mask m^a (steps past the episode end or across a provenance break are masked, eq. 3),
   normalised proprioception, the rows of its local and multi-horizon targets (-1 = invalid pair,
   masked in eq. 6 and 11) and its advantage condition.
2. ``train_actor``: AdamW on the trainable parameters (LoRA, placeholders, action expert,
   predictors) with warm-up and cosine decay; each labelled condition is dropped to null with
   probability ``label_dropout`` (sec. 3.3); flow noise and time come from the seeded generator.
3. The checkpoint directory holds the actor (safetensors), its tokenizer and the normaliser.
"""

from __future__ import annotations

import collections
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pyarrow as pa
import torch
from safetensors.torch import load_file
from tqdm import tqdm

from pave_core.distributed import SINGLE, World, sum_over_ranks
from pave_core.features import Features, Targets, concat_targets
from pave_core.models.action_expert import chunk_flow_matching_loss
from pave_core.models.actor import WEIGHTS_FILE, ActorBatch, WorldActionActor, parameter_counts, save_actor
from pave_core.models.config import ActorConfig
from pave_core.models.seeding import ActorSeeds
from pave_core.models.tokenizer import build_word_tokenizer, load_tokenizer, tokenize_prompts
from pave_core.normalizer import NORMALIZER_FILE, ActionScaling, Normalizer
from pave_core.runtime import CPU, Runtime
from pave_core.sim.tasks import FAMILIES, TASKS
from pave_core.targets import LOCAL_HORIZON, horizon_label
from pave_core.train.step import actor_loss_module, actor_update

CONDITIONS = ("positive", "negative", "null")
# What ``TrainingPart.condition_of`` returns for an anchor that trains the predictive losses only:
# its chunk is no valid action chunk (ineligible, or filtered out by a control), so its action mask
# is all 0 (no L_FM), while its local and multi-horizon pairs count wherever they are valid (eq. 6,
# 11: the pair masks, not the chunk, decide those terms).
PREDICTIVE_ONLY = "predictive-only"


@dataclass
class TrainingSet:
    current: torch.Tensor  # (F, N_v, d_v) float16, cached E(o_t)
    shifted: torch.Tensor | None  # (F, K, N_v, d_v) float16, E of K shifted copies of o_t, or None
    targets: Targets  # (P, N_v, d_v): cached E_pair, float16, or formed from frames when gathered
    chunks: torch.Tensor  # (F, H, 7) normalised action chunks
    chunk_mask: torch.Tensor  # (F, H) bool, m^a
    proprio: torch.Tensor  # (F, 9) normalised
    local_row: torch.Tensor  # (F,) int64, -1 where the pair is invalid
    mh_rows: torch.Tensor  # (F, K) int64, -1 where invalid
    instructions: list[str]  # (F,)
    tasks: np.ndarray  # (F,) task names
    conditions: list[str]  # (F,) positive / negative / null before dropout
    groups: np.ndarray  # (F,) the TrainingPart group of each anchor (demo, pool)
    episodes: np.ndarray  # (F,) episode ids
    sample_weight: torch.Tensor  # (F,) relative sampling probability
    normalizer: Normalizer


def _chunks(frames: pa.Table, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Action chunk a_{t:t+H-1} of each anchor and its mask: valid where the step lies inside the
    episode and in the anchor's provenance segment (endpoint replication is no real action)."""
    count = frames.num_rows
    if count == 0:
        return np.zeros((0, horizon, 7), np.float32), np.zeros((0, horizon), bool)
    episode = np.asarray(frames["episode_id"].to_pylist())
    segment = frames["segment"].to_numpy()
    t = frames["t"].to_numpy()
    actions = np.asarray(frames["action"].to_pylist(), np.float32)
    steps = np.arange(count)[:, None] + np.arange(horizon)[None, :]
    inside = steps < count
    steps = np.minimum(steps, count - 1)
    same = (inside & (episode[steps] == episode[:, None]) & (segment[steps] == segment[:, None])
            & (t[steps] == t[:, None] + np.arange(horizon)[None, :]))
    return actions[steps] * same[..., None], same


def _target_rows(features: Features, fractions: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """(local_row (F,), mh_rows (F, K)) for the anchors of features.frames, -1 where invalid."""
    index = features.targets_index
    key = {(e, t): i for i, (e, t) in enumerate(zip(features.frames["episode_id"].to_pylist(),
                                                    features.frames["t"].to_pylist()))}
    columns = [LOCAL_HORIZON] + [horizon_label(rho) for rho in fractions]
    rows = np.full((len(key), len(columns)), -1, dtype=np.int64)
    column_of = {name: j for j, name in enumerate(columns)}
    target_row = index["target_row"].to_pylist()
    for e, t, h, r in zip(index["episode_id"].to_pylist(), index["t"].to_pylist(),
                          index["horizon"].to_pylist(), target_row):
        if r is not None and h in column_of:
            rows[key[(e, t)], column_of[h]] = r
    return rows[:, 0], rows[:, 1:]


@dataclass(frozen=True)
class TrainingPart:
    """One source of anchors: a features artifact, which of its anchors train under which condition
    (``condition_of(frame) -> 'positive' | 'negative' | 'null' | PREDICTIVE_ONLY | None``, None = not
    trained on at all), and
    the share of every batch its ``group`` gets, spread evenly over all the group's anchors (the 3:1
    demo:evolution mixture of eq. 19: every pooled anchor is equally likely, whatever its round)."""

    features: Features
    condition_of: Callable[[dict], str | None]
    share: float = 1.0
    group: str = "all"


def build_training_set(parts: Sequence[TrainingPart], fractions: Sequence[float], horizon: int,
                       normalizer: Normalizer | None = None, balance_tasks: bool = False,
                       action_scaling: ActionScaling = "zscore") -> TrainingSet:
    """The anchors of all parts, normalised with ``normalizer`` (fitted on them with
    ``action_scaling`` if None).

    ``balance_tasks`` splits each group's share evenly over its tasks before spreading it over their
    anchors, so a task with short episodes (Lift: 35 steps) is not drowned by one with long ones
    (PickPlaceCan: 160 steps, 4.7x the anchors for the same number of demonstrations)."""
    pieces, target_offset = [], 0
    if len({None if part.features.shifted is None else part.features.shifted.shape[1] for part in parts}) > 1:
        raise ValueError("features encoded with different encode.shift_copies cannot train together")
    for part in parts:
        frames = part.features.frames
        chunks, mask = _chunks(frames, horizon)
        local_row, mh_rows = _target_rows(part.features, fractions)
        conditions = [part.condition_of(row) for row in frames.to_pylist()]
        predictive_only = np.array([c == PREDICTIVE_ONLY for c in conditions], dtype=bool)
        mask = mask & ~predictive_only[:, None]
        conditions = ["null" if c == PREDICTIVE_ONLY else c for c in conditions]
        keep = np.array([c is not None for c in conditions], dtype=bool)
        if keep.any():
            feature_rows = torch.from_numpy(frames["feature_row"].to_numpy()[keep])
            shift = lambda rows: np.where(rows >= 0, rows + target_offset, -1)  # noqa: E731
            pieces.append({
                "current": part.features.current[feature_rows],
                "shifted": None if part.features.shifted is None else part.features.shifted[feature_rows],
                "chunks": chunks[keep], "mask": mask[keep],
                "actions": np.asarray(frames["action"].to_pylist(), np.float32)[keep],
                "proprio": np.asarray(frames["proprio"].to_pylist(), np.float32)[keep],
                "local_row": shift(local_row[keep]), "mh_rows": shift(mh_rows[keep]),
                "instructions": [i for i, k in zip(frames["instruction"].to_pylist(), keep) if k],
                "tasks": np.asarray(frames["task"].to_pylist())[keep],
                "episodes": np.asarray(frames["episode_id"].to_pylist())[keep],
                "conditions": [c for c in conditions if c is not None], "group": part.group,
                "share": part.share})
        target_offset += len(part.features.targets)
    if not pieces:
        raise ValueError("no anchor to train on (no successful demonstration?)")
    # an anchor's weight: its group's share, split over the group's tasks when balancing, then
    # evenly over the anchors of that (group, task); an empty group leaves its share to the others
    stratum = lambda piece: [(piece["group"], task if balance_tasks else "") for task in piece["tasks"]]  # noqa: E731
    anchors = collections.Counter(key for piece in pieces for key in stratum(piece))
    strata_per_group = collections.Counter(group for group, _ in anchors)
    for piece in pieces:
        piece["weight"] = np.array([piece["share"] / strata_per_group[key[0]] / anchors[key]
                                    for key in stratum(piece)], dtype=np.float64)
    cat = lambda key: np.concatenate([p[key] for p in pieces])  # noqa: E731
    normalizer = normalizer or Normalizer.fit(cat("actions"), cat("proprio"), action_scaling)
    mask = cat("mask")
    chunks = (cat("chunks") - normalizer.action_mean) / normalizer.action_std * mask[..., None]
    return TrainingSet(
        current=torch.cat([p["current"] for p in pieces]),
        shifted=None if pieces[0]["shifted"] is None else torch.cat([p["shifted"] for p in pieces]),
        targets=concat_targets([part.features.targets for part in parts]),
        chunks=torch.from_numpy(chunks.astype(np.float32)), chunk_mask=torch.from_numpy(mask),
        proprio=torch.from_numpy((cat("proprio") - normalizer.proprio_mean) / normalizer.proprio_std),
        local_row=torch.from_numpy(cat("local_row")), mh_rows=torch.from_numpy(cat("mh_rows")),
        instructions=[i for p in pieces for i in p["instructions"]], tasks=cat("tasks"),
        conditions=[c for p in pieces for c in p["conditions"]],
        groups=np.concatenate([[p["group"]] * len(p["tasks"]) for p in pieces]), episodes=cat("episodes"),
        sample_weight=torch.from_numpy(cat("weight") / cat("weight").sum()), normalizer=normalizer)


def make_tokenizer(config: ActorConfig):
    """Word-level tokenizer over every task's instruction (so it is the same in every round), or the
    local Qwen tokenizer for a pretrained backbone. The robosuite tasks' words come first, the LIBERO
    tasks' new words after them, so the robosuite words keep the ids they had before LIBERO was
    registered (and an actor trained on them the same bytes). LIBERO-PRO's variants are left out: they
    are evaluation conditions, so their new words (paraphrases) are [UNK] like the robustness suite's,
    and registering them changed no id."""
    if config.backbone.pretrained_path is not None:
        return load_tokenizer(config.backbone.pretrained_path)
    families = [[task.instruction for task in TASKS.values() if task.family == family and task.original is None]
                for family in FAMILIES]
    return build_word_tokenizer(families[0], config.backbone.vocab_size, extra=[i for f in families[1:] for i in f])


def _gather_targets(data: TrainingSet, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Target tokens for target rows (any shape); invalid rows (-1) give zeros and mask 0."""
    valid = rows >= 0
    tokens = data.targets[rows.clamp(min=0)].float() * valid[..., None, None]
    return tokens, valid.float()


def _current_tokens(data: TrainingSet, idx: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """The anchors' cached E(o_t); with shifted copies, the clean one or a copy, uniformly per anchor."""
    tokens = data.current[idx].float()
    if data.shifted is not None:
        copy = torch.randint(0, data.shifted.shape[1] + 1, (len(idx),), generator=generator)
        drawn = copy > 0  # only the anchors that drew a shifted copy are gathered again
        tokens[drawn] = data.shifted[idx[drawn], copy[drawn] - 1].float()
    return tokens


def make_batch(data: TrainingSet, idx: torch.Tensor, tokenizer, config: ActorConfig,
               generator: torch.Generator, label_dropout: float) -> ActorBatch:
    conditions = [data.conditions[i] for i in idx.tolist()]
    dropped = torch.rand(len(conditions), generator=generator) < label_dropout
    conditions = ["null" if drop else c for c, drop in zip(conditions, dropped.tolist())]
    prompt_ids, prompt_mask = tokenize_prompts(tokenizer, [data.instructions[i] for i in idx.tolist()], conditions)
    batch: ActorBatch = {
        "current_tokens": _current_tokens(data, idx, generator), "prompt_ids": prompt_ids, "prompt_mask": prompt_mask,
        "actions": data.chunks[idx], "action_mask": data.chunk_mask[idx].float(), "proprio": data.proprio[idx]}
    if config.lambda_local > 0:
        batch["local_targets"], batch["local_mask"] = _gather_targets(data, data.local_row[idx])
    if config.lambda_mh > 0:
        batch["mh_targets"], batch["mh_mask"] = _gather_targets(data, data.mh_rows[idx])
    return batch


@torch.no_grad()
def condition_losses(actor: WorldActionActor, data: TrainingSet, tokenizer, rows: np.ndarray, draws: int,
                     seed: int, batch_size: int = 128, device: torch.device | str = "cpu") -> dict[str, np.ndarray]:
    """Each anchor of ``rows``'s flow-matching loss (eq. 3 per chunk, clean E(o_t), averaged over
    ``draws`` seeded (noise, tau) pairs) under every condition, the same draws for all three, so
    that their differences are the condition's alone (pave_core.diagnostics.condition_use)."""
    actor.eval().to(device)
    generator = torch.Generator().manual_seed(seed)  # drawn on the CPU: the same draws on any device
    shape = (draws, len(rows), *data.chunks.shape[1:])
    noise, tau = torch.randn(shape, generator=generator), torch.rand((draws, len(rows)), generator=generator)
    losses = {c: np.zeros(len(rows)) for c in CONDITIONS}
    for start in range(0, len(rows), batch_size):
        idx = torch.from_numpy(np.asarray(rows[start:start + batch_size]))
        span = slice(start, start + len(idx))
        instructions = [data.instructions[i] for i in idx.tolist()]
        chunk = {"current_tokens": data.current[idx].float(), "actions": data.chunks[idx],
                 "action_mask": data.chunk_mask[idx].float(), "proprio": data.proprio[idx]}
        for condition, loss in losses.items():
            prompt_ids, prompt_mask = tokenize_prompts(tokenizer, instructions, [condition] * len(idx))
            for draw in range(draws):
                batch: ActorBatch = {**chunk, "prompt_ids": prompt_ids, "prompt_mask": prompt_mask,
                                     "noise": noise[draw, span], "tau": tau[draw, span]}
                batch = {key: value.to(device) for key, value in batch.items()}
                velocity, target, _ = actor.flow_velocities(batch)
                loss[span] += chunk_flow_matching_loss(velocity, target, batch["action_mask"]).cpu().numpy() / draws
    return losses


def curriculum_weights(data: TrainingSet, tasks: Sequence[str]) -> torch.Tensor:
    """Sampling weights of a curriculum's first phase: ``data``'s, kept on ``tasks`` and renormalised
    (so task-balanced weights stay balanced among those tasks)."""
    missing = sorted(set(tasks) - set(data.tasks.tolist()))
    if missing:
        raise ValueError(f"curriculum tasks with no anchor to train on: {missing}")
    weight = data.sample_weight * torch.from_numpy(np.isin(data.tasks, list(tasks)))
    return weight / weight.sum()


def _learning_rate(step: int, base: float, warmup: int, total: int) -> float:
    if step < warmup:
        return base * (step + 1) / warmup
    progress = (step - warmup) / max(1, total - warmup)
    return base * 0.5 * (1.0 + math.cos(math.pi * progress))


def train_actor(config: ActorConfig, encoder_file: Path, data: TrainingSet, out_dir: Path | None, *, steps: int,
                batch_size: int, lr: float, weight_decay: float, warmup_steps: int, label_dropout: float,
                seed: int, log_every: int, init_seed: int = 0, init_from: Path | None = None,
                curriculum_tasks: Sequence[str] = (), curriculum_steps: int = 0, runtime: Runtime = CPU,
                world: World = SINGLE) -> list[dict]:
    """Train and save an actor into ``out_dir`` (None: train only, a data-parallel rank other than
    0); returns the training log rows.

    Frozen parts are drawn from ``init_seed`` (model.init_seed), trainable parts, batches, label
    dropout and flow noise from ``seed`` (actor.seed). The first ``curriculum_steps`` updates sample
    only anchors of ``curriculum_tasks``. The model runs on ``runtime``'s device and precision; in a
    data-parallel ``world`` each rank computes its share of every batch_size batch."""
    actor = WorldActionActor(config, load_pretrained=init_from is None, seeds=ActorSeeds(init_seed, seed))
    torch.manual_seed(seed)  # flow noise and time
    if init_from is not None:  # later rounds restart from the base actor (sec. 3.3)
        actor.load_state_dict(load_file(init_from / WEIGHTS_FILE), strict=True)
    # the encoder that made the cached features is the one the deployed actor must run
    actor.encoder.load_state_dict(load_file(encoder_file), strict=True)
    actor.to(runtime.device).train()
    tokenizer = make_tokenizer(config)
    parameters = actor.trainable_parameters()
    optimizer = torch.optim.AdamW(parameters, lr=lr, weight_decay=weight_decay)
    loss_of = actor_loss_module(actor, world, runtime)
    generator = torch.Generator().manual_seed(seed)
    first_phase = curriculum_weights(data, curriculum_tasks) if curriculum_steps > 0 else data.sample_weight
    log = []
    bar = tqdm(range(steps), desc="actor", unit="step", dynamic_ncols=True, disable=not world.writes)
    for step in bar:
        for group in optimizer.param_groups:
            group["lr"] = _learning_rate(step, lr, warmup_steps, steps)
        weight = first_phase if step < curriculum_steps else data.sample_weight
        idx = torch.multinomial(weight, batch_size, replacement=True, generator=generator)
        losses = actor_update(loss_of, make_batch(data, idx, tokenizer, config, generator, label_dropout),
                              optimizer, parameters, runtime, world)
        if step % log_every == 0 or step == steps - 1:
            losses = sum_over_ranks(losses, world)
            row = {"step": step, **{k: v.item() for k, v in losses.items()}, "lr": optimizer.param_groups[0]["lr"]}
            log.append(row)
            bar.set_postfix(loss=f"{row['loss']:.3f}", fm=f"{row['fm']:.3f}")
    if out_dir is None:
        return log
    actor.eval()
    save_actor(actor, out_dir)
    tokenizer.save_pretrained(str(out_dir))
    data.normalizer.save(out_dir / NORMALIZER_FILE)
    (out_dir / "parameters.json").write_text(json.dumps(parameter_counts(actor), indent=2) + "\n")
    return log
