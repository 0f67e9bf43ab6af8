"""A fresh value critic per round on the cumulative pool D_<=r, and its predictions (sec. 3.2).

1. ``frozen_state_tokens``: the state tokens the critic reads, computed once per anchor with the
   base actor's frozen modules (encoder output cached in the features, frozen projector, Qwen with
   its LoRA adapters disabled, the bare instruction as text).
2. ``value_targets``: y_t = G_t / (2 M_task) of every anchor (eq. 13).
3. ``train_critic``: two-hot cross-entropy (eq. 14) or MSE for the scalar ablation.
4. ``score_pool``: V(s_t) for every anchor, in-sample (the paper) or K-fold cross-fitted by episode.
"""

from __future__ import annotations

import hashlib
from typing import Sequence

import numpy as np
import torch
from tqdm import tqdm

from pave_core.models.actor import WorldActionActor
from pave_core.models.critic import CriticConfig, ValueCritic
from pave_core.models.tokenizer import tokenize_prompts
from pave_core.values import distributional_value_loss, episode_rewards, normalized_return, returns_to_go, two_hot


VALUES_FILE = "values.parquet"
CALIBRATION_FILE = "calibration.json"


@torch.no_grad()
def frozen_state_tokens(actor: WorldActionActor, tokenizer, current: torch.Tensor, instructions: Sequence[str],
                        batch_size: int = 256) -> torch.Tensor:
    """(F, N_v, d_v) cached E(o_t) -> (F, N_v, d_l) frozen backbone states at the visual positions."""
    actor.eval()
    out = []
    with actor.backbone.qwen.disable_adapter():
        for start in range(0, len(current), batch_size):
            ids, mask = tokenize_prompts(tokenizer, instructions[start:start + batch_size],
                                         ["null"] * len(instructions[start:start + batch_size]))
            visual, _ = actor.backbone(current[start:start + batch_size].float(), ids, mask)
            out.append(visual.half())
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
    if critic.cfg.kind == "distributional":
        target = torch.from_numpy(two_hot(y.numpy(), critic.supports.numpy())).float()
        return distributional_value_loss(outputs, target)
    return torch.nn.functional.mse_loss(outputs[:, 0], y.float())


def train_critic(cfg: CriticConfig, states: torch.Tensor, proprio: torch.Tensor, y: np.ndarray, *,
                 steps: int, batch_size: int, lr: float, seed: int, desc: str = "critic") -> tuple[ValueCritic, list[dict]]:
    torch.manual_seed(seed)
    critic = ValueCritic(cfg, states.shape[-1], proprio.shape[-1])
    optimizer = torch.optim.AdamW(critic.parameters(), lr=lr, weight_decay=0.01)
    generator = torch.Generator().manual_seed(seed)
    targets = torch.from_numpy(y)
    log = []
    for step in tqdm(range(steps), desc=desc, unit="step", dynamic_ncols=True):
        idx = torch.randint(len(states), (batch_size,), generator=generator)
        loss = _loss(critic, critic(states[idx].float(), proprio[idx]), targets[idx])
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if step % 50 == 0 or step == steps - 1:
            log.append({"step": step, "loss": loss.item()})
    return critic.eval(), log


@torch.no_grad()
def predict_values(critic: ValueCritic, states: torch.Tensor, proprio: torch.Tensor, batch_size: int = 512) -> np.ndarray:
    values = [critic.value(critic(states[i:i + batch_size].float(), proprio[i:i + batch_size]))
              for i in range(0, len(states), batch_size)]
    return torch.cat(values).double().numpy()


def episode_folds(episode_ids: Sequence[str], folds: int) -> np.ndarray:
    """Fold of each row's episode: a stable hash, so an episode keeps its fold across rounds."""
    return np.array([int(hashlib.sha256(e.encode()).hexdigest(), 16) % folds for e in episode_ids])


def score_pool(cfg: CriticConfig, states: torch.Tensor, proprio_raw: np.ndarray, y: np.ndarray,
               episode_ids: Sequence[str], *, folds: int, steps: int, batch_size: int, lr: float,
               seed: int) -> tuple[np.ndarray, np.ndarray, list[ValueCritic], list[dict]]:
    """(V(s_t) of every anchor, the fold that scored it, the critics, the training log).

    ``folds`` 0: one critic trained on all anchors scores them all (in-sample, as the paper);
    K >= 2: each episode is scored by the critic that did not train on its fold."""
    mean, std = proprio_raw.mean(0), np.maximum(proprio_raw.std(0), 1e-3)
    proprio = torch.from_numpy((proprio_raw - mean) / std).float()
    if folds == 0:
        critic, log = train_critic(cfg, states, proprio, y, steps=steps, batch_size=batch_size, lr=lr, seed=seed)
        return predict_values(critic, states, proprio), np.full(len(y), -1), [critic], log
    fold = episode_folds(episode_ids, folds)
    values, critics, log = np.full(len(y), np.nan), [], []
    for k in range(folds):
        train = torch.from_numpy(np.flatnonzero(fold != k))
        held = np.flatnonzero(fold == k)
        if len(train) == 0 or len(held) == 0:
            raise ValueError(f"cross-fitting fold {k} of {folds} has no training or no scored episode")
        critic, fold_log = train_critic(cfg, states[train], proprio[train], y[train.numpy()], steps=steps,
                                        batch_size=batch_size, lr=lr, seed=seed + k, desc=f"critic fold {k}")
        values[held] = predict_values(critic, states[torch.from_numpy(held)], proprio[torch.from_numpy(held)])
        critics.append(critic)
        log += [{**row, "fold": k} for row in fold_log]
    return values, fold, critics, log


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
