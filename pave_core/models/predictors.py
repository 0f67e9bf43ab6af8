"""Training-only transition predictors P_delta (eq. 6) and P_MH (eq. 10) and their cosine loss.

Neither is used online: their outputs never reach the action expert; they shape the shared LoRA
representation V_t through the losses only.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def masked_cosine_loss(pred: Tensor, target: Tensor, pair_mask: Tensor, total: Tensor | None = None) -> Tensor:
    """Paper eqs. 6 and 11: sum(m * [1 - cos(Y_hat, Y)]) / sum(m).

    cos is token-wise and averaged over the N_v tokens of a pair; pred/target are (..., N_v, d_v)
    and pair_mask has the leading shape (B,) for eq. 6 or (B, K) for eq. 11. No valid pair -> 0.
    ``total`` replaces sum(m) for a data-parallel shard (the global batch's sum).
    """
    per_pair = (1.0 - F.cosine_similarity(pred, target, dim=-1)).mean(dim=-1)
    mask = pair_mask.to(per_pair.dtype)
    return (per_pair * mask).sum() / (mask.sum() if total is None else total).clamp(min=1.0)


def _token_mlp(in_dim: int, hidden: int, out_dim: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(in_dim, hidden), nn.GELU(), nn.Linear(hidden, out_dim))


class LocalPredictor(nn.Module):
    """P_delta: token-wise MLP from Qwen visual states V_t (d_l) to local targets Y^delta (d_v)."""

    def __init__(self, in_dim: int, hidden: int, out_dim: int) -> None:
        super().__init__()
        self.mlp = _token_mlp(in_dim, hidden, out_dim)

    def forward(self, visual_states: Tensor) -> Tensor:
        """(B, N_v, d_l) -> (B, N_v, d_v)."""
        return self.mlp(visual_states)


class MultiHorizonPredictor(nn.Module):
    """P_MH, paper eq. 10: Y_hat_{t,k} = P_MH(V_t + e_k), one MLP shared by all K horizons."""

    def __init__(self, in_dim: int, hidden: int, out_dim: int, num_horizons: int) -> None:
        super().__init__()
        self.horizon_embedding = nn.Parameter(torch.randn(num_horizons, in_dim) * 0.02)
        self.mlp = _token_mlp(in_dim, hidden, out_dim)

    def forward(self, visual_states: Tensor) -> Tensor:
        """(B, N_v, d_l) -> (B, K, N_v, d_v); e_k is broadcast over all visual positions."""
        return self.mlp(visual_states.unsqueeze(1) + self.horizon_embedding[None, :, None, :])
