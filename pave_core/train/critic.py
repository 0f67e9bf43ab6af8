"""A fresh value critic per round on the cumulative pool D_<=r, and its predictions (sec. 3.2).

1. ``frozen_state_tokens``: the state tokens the critic reads, computed once per anchor with the
   base actor's frozen modules (encoder output cached in the features, frozen projector, Qwen with
   its LoRA adapters disabled, the bare instruction as text).
2. ``value_targets``: y_t = G_t / (2 M_task) of every anchor (eq. 13).
3. ``train_critic``: two-hot cross-entropy (eq. 14) or MSE for the scalar ablation.
4. ``score_pool``: V(s_t) for every anchor, in-sample (the paper) and K-fold cross-fitted by episode
   (both every round: the labels use one, the label diagnostics compare the two).
5. ``score_outside_pool``: V(s_t) of states no critic trained on (the demonstrations').
"""

from __future__ import annotations

import hashlib
import multiprocessing as mp
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch
from tqdm import tqdm

from pave_core.distributed import SINGLE, World, data_parallel, sum_over_ranks
from pave_core.episodes.splits import episode_start
from pave_core.models.actor import WorldActionActor
from pave_core.models.critic import CriticConfig, ValueCritic
from pave_core.models.tokenizer import tokenize_prompts
from pave_core.runtime import CPU, Runtime
from pave_core.values import distributional_value_loss, episode_rewards, normalized_return, returns_to_go, two_hot


@torch.no_grad()
def frozen_state_tokens(actor: WorldActionActor, tokenizer, current: torch.Tensor, instructions: Sequence[str],
                        batch_size: int = 256, runtime: Runtime = CPU) -> torch.Tensor:
    """(F, N_v, d_v) cached E(o_t) -> (F, N_v + 1, d_l) frozen backbone states of s_t = (o_t, l): the
    visual positions, then the instruction's last token (``WorldActionBackbone.state_tokens``).
    ``actor`` lives on ``runtime``'s device; the states come back to the CPU."""
    actor.eval()
    out = []
    with actor.backbone.qwen.disable_adapter():
        for start in tqdm(range(0, len(current), batch_size), desc="critic states", unit="batch",
                          dynamic_ncols=True):
            ids, mask = tokenize_prompts(tokenizer, instructions[start:start + batch_size],
                                         ["null"] * len(instructions[start:start + batch_size]))
            with runtime.autocast():
                states = actor.backbone.state_tokens(current[start:start + batch_size].float().to(runtime.device),
                                                     ids.to(runtime.device), mask.to(runtime.device))
            out.append(states.half().cpu())
    return torch.cat(out)


def value_targets(episode_ids: Sequence[str], t: np.ndarray, length: np.ndarray, success: np.ndarray,
                  task_horizon: np.ndarray) -> np.ndarray:
    """y_t of eq. 13 for each anchor row (rows of one episode need not be contiguous)."""
    y = np.empty(len(t))
    cache: dict[str, np.ndarray] = {}
    for i, episode in enumerate(episode_ids):
        if episode not in cache:
            rewards = episode_rewards(int(length[i]), bool(success[i]), int(task_horizon[i]))
            cache[episode] = normalized_return(returns_to_go(rewards), int(task_horizon[i]))
        y[i] = cache[episode][t[i]]
    return y


def _loss(critic: ValueCritic, outputs: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """The batch mean of eq. 14 (or of the squared error); ``y`` on the CPU, outputs anywhere."""
    if critic.cfg.kind == "distributional":
        target = torch.from_numpy(two_hot(y.numpy(), critic.supports.cpu().numpy())).float()
        return distributional_value_loss(outputs, target.to(outputs.device))
    return torch.nn.functional.mse_loss(outputs[:, 0], y.float().to(outputs.device))


def train_critic(cfg: CriticConfig, states: torch.Tensor, proprio: torch.Tensor, y: np.ndarray, *,
                 steps: int, batch_size: int, lr: float, seed: int, desc: str = "critic", runtime: Runtime = CPU,
                 world: World = SINGLE) -> tuple[ValueCritic, list[dict]]:
    """A fresh critic on ``runtime``'s device; in a data-parallel ``world`` every rank draws the
    global batch and computes its equal share, so DDP's gradient average is the global batch mean's."""
    torch.manual_seed(seed)
    critic = ValueCritic(cfg, states.shape[-1], proprio.shape[-1]).to(runtime.device)
    optimizer = torch.optim.AdamW(critic.parameters(), lr=lr, weight_decay=0.01)
    model = data_parallel(critic, world, runtime.device)
    generator = torch.Generator().manual_seed(seed)
    targets = torch.from_numpy(y)
    log = []
    for step in tqdm(range(steps), desc=desc, unit="step", dynamic_ncols=True, disable=not world.writes):
        idx = torch.randint(len(states), (batch_size,), generator=generator)[world.shard(batch_size)]
        with runtime.autocast():
            outputs = model(states[idx].float().to(runtime.device), proprio[idx].to(runtime.device))
        loss = _loss(critic, outputs.float(), targets[idx])
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if step % 50 == 0 or step == steps - 1:
            log.append({"step": step, "loss": sum_over_ranks({"loss": loss}, world)["loss"].item() / world.size})
    return critic.eval(), log


@torch.no_grad()
def predict_values(critic: ValueCritic, states: torch.Tensor, proprio: torch.Tensor, batch_size: int = 512,
                   runtime: Runtime = CPU) -> np.ndarray:
    values = []
    for i in range(0, len(states), batch_size):
        with runtime.autocast():
            outputs = critic(states[i:i + batch_size].float().to(runtime.device),
                             proprio[i:i + batch_size].to(runtime.device))
        values.append(critic.value(outputs.float()).cpu())
    return torch.cat(values).double().numpy()


def episode_folds(episode_ids: Sequence[str], folds: int) -> np.ndarray:
    """Fold of each row's episode: initial states (every attempt from one start shares a fold, so
    no cross-fit critic saw the start it scores) in the order of their ids' sha256, dealt
    round-robin, so folds differ in size by at most one start and depend on the ids alone."""
    starts = [episode_start(e) for e in episode_ids]
    order = sorted(set(starts), key=lambda e: hashlib.sha256(e.encode()).hexdigest())
    fold_of = {start: rank % folds for rank, start in enumerate(order)}
    return np.array([fold_of[s] for s in starts])


@dataclass
class PoolScores:
    """V(s_t) of every pooled anchor, scored two ways (sec. 3.2 and its cross-fitted extension)."""

    in_sample: np.ndarray  # one critic trained on every anchor scores them all (the paper)
    cross_fit: np.ndarray  # each episode scored by the critic of the folds that did not hold it
    fold: np.ndarray  # the cross-fit fold of each anchor's episode
    critics: list[ValueCritic]  # the in-sample critic, then one per fold
    log: list[dict]  # training losses; "fold" -1 = the in-sample critic
    proprio_mean: np.ndarray  # the pool's proprioception statistics every critic reads it through
    proprio_std: np.ndarray


def _train_job(job: tuple) -> tuple[ValueCritic, list[dict]]:
    cfg, states, proprio, y, kwargs = job
    torch.set_num_threads(1)  # the same bytes in a worker process as in the caller
    return train_critic(cfg, states, proprio, y, **kwargs)


def score_pool(cfg: CriticConfig, states: torch.Tensor, proprio_raw: np.ndarray, y: np.ndarray,
               episode_ids: Sequence[str], *, folds: int, steps: int, batch_size: int, lr: float,
               seed: int, workers: int = 1, runtime: Runtime = CPU, world: World = SINGLE) -> PoolScores:
    """Train the in-sample critic and the ``folds`` cross-fit critics (``workers`` processes at a
    time; each critic's bytes do not depend on where it trained) and score every anchor with both.
    In a data-parallel ``world`` the critics train one after another, each over every rank."""
    mean, std = proprio_raw.mean(0), np.maximum(proprio_raw.std(0), 1e-3)
    proprio = torch.from_numpy((proprio_raw - mean) / std).float()
    fold = episode_folds(episode_ids, folds)
    subsets = [np.arange(len(y))] + [np.flatnonzero(fold != k) for k in range(folds)]
    starts = len({episode_start(e) for e in episode_ids})
    if starts < folds:
        raise ValueError(f"cross-fitting needs at least {folds} initial states (critic.cross_fit_folds), "
                         f"the pool has {starts}")
    jobs = [(cfg, states[torch.from_numpy(rows)], proprio[torch.from_numpy(rows)], y[rows],
             {"steps": steps, "batch_size": batch_size, "lr": lr, "seed": seed + k,
              "desc": "critic" if k == 0 else f"critic fold {k - 1}", "runtime": runtime, "world": world})
            for k, rows in enumerate(subsets)]
    if workers > 1 and world.size == 1:
        with mp.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
            trained = pool.map(_train_job, jobs, chunksize=1)
    else:
        trained = [_train_job(job) for job in jobs]
    critics = [critic for critic, _ in trained]
    cross_fit = np.full(len(y), np.nan)
    for k in range(folds):
        held = np.flatnonzero(fold == k)
        cross_fit[held] = predict_values(critics[k + 1], states[torch.from_numpy(held)], proprio[torch.from_numpy(held)],
                                         runtime=runtime)
    log = [{**row, "fold": k - 1} for k, (_, rows) in enumerate(trained) for row in rows]
    return PoolScores(in_sample=predict_values(critics[0], states, proprio, runtime=runtime), cross_fit=cross_fit,
                      fold=fold, critics=critics, log=log, proprio_mean=mean, proprio_std=std)


def score_outside_pool(scores: PoolScores, states: torch.Tensor, proprio_raw: np.ndarray,
                       runtime: Runtime = CPU) -> tuple[np.ndarray, np.ndarray]:
    """V(s_t) of states outside the pool, as (in-sample, cross-fit): the in-sample critic's, and the
    mean of the fold critics' (none of them saw these states, as no fold critic saw the episode it
    cross-fits)."""
    proprio = torch.from_numpy((proprio_raw - scores.proprio_mean) / scores.proprio_std).float()
    in_sample = predict_values(scores.critics[0], states, proprio, runtime=runtime)
    folds = [predict_values(critic, states, proprio, runtime=runtime) for critic in scores.critics[1:]]
    return in_sample, np.mean(folds, axis=0)


def calibration_table(values: np.ndarray, y: np.ndarray, bins: int) -> list[dict]:
    """Predicted V against realised normalised return, in equal-width bins of V on [-1, 0]."""
    edges = np.linspace(-1.0, 0.0, bins + 1)
    which = np.clip(np.digitize(values, edges[1:-1]), 0, bins - 1)
    rows = []
    for b in range(bins):
        members = which == b
        rows.append({"bin": b, "low": float(edges[b]), "high": float(edges[b + 1]), "count": int(members.sum()),
                     "mean_value": float(values[members].mean()) if members.any() else None,
                     "mean_return": float(y[members].mean()) if members.any() else None})
    return rows
