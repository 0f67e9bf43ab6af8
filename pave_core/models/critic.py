"""Token-fusion state-value critic V_phi(s_t) (paper sec. 3.2, Table 12).

The state s_t = (o_t, l, q_t) reaches the critic as the frozen backbone's hidden states of the
visual tokens and of the instruction's last token (frozen V-JEPA -> frozen projector -> frozen Qwen
without LoRA, computed once per frame; under the causal mask only that last token has read the
whole instruction), plus eight proprioceptive tokens and one learned value-query token. A small trainable
transformer fuses them; the value query's output gives 201 logits over equally spaced supports on
[-1, 0] (distributional, eq. 14-15) or one scalar (the regression ablation of Table 12). The critic
sees no action, so it estimates V(s), not Q(s, a).
"""

from __future__ import annotations

from typing import Literal

import torch
from pydantic import BaseModel, ConfigDict
from torch import Tensor, nn

from pave_core.values import expected_value, value_supports


class CriticConfig(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    # "distributional": 201-bin two-hot cross-entropy (the paper's); "scalar": MSE regression.
    kind: Literal["distributional", "scalar"] = "distributional"
    num_bins: int = 201
    # Width of the trainable fusion transformer (the paper's head has ~0.69M parameters).
    width: int = 128
    num_layers: int = 2
    num_heads: int = 4
    num_proprio_tokens: int = 8


class ValueCritic(nn.Module):
    def __init__(self, cfg: CriticConfig, state_dim: int, proprio_dim: int) -> None:
        super().__init__()
        self.cfg = cfg
        self.state_projection = nn.Linear(state_dim, cfg.width)
        self.proprio_tokens = nn.Linear(proprio_dim, cfg.num_proprio_tokens * cfg.width)
        self.value_query = nn.Parameter(torch.randn(1, 1, cfg.width) * 0.02)
        layer = nn.TransformerEncoderLayer(cfg.width, cfg.num_heads, 4 * cfg.width, dropout=0.0,
                                           batch_first=True, norm_first=True)
        self.fusion = nn.TransformerEncoder(layer, cfg.num_layers, enable_nested_tensor=False)
        self.head = nn.Linear(cfg.width, cfg.num_bins if cfg.kind == "distributional" else 1)
        self.register_buffer("supports", torch.as_tensor(value_supports(cfg.num_bins), dtype=torch.float32),
                             persistent=False)

    def forward(self, state_tokens: Tensor, proprio: Tensor) -> Tensor:
        """(B, N, state_dim), (B, proprio_dim) -> logits (B, num_bins), or (B, 1) for scalar."""
        batch = state_tokens.shape[0]
        tokens = torch.cat([
            self.state_projection(state_tokens),
            self.proprio_tokens(proprio).view(batch, self.cfg.num_proprio_tokens, self.cfg.width),
            self.value_query.expand(batch, -1, -1)], dim=1)
        return self.head(self.fusion(tokens)[:, -1])

    def value(self, outputs: Tensor) -> Tensor:
        """V_phi(s): the distribution's expectation (eq. 15), or the regressed scalar in [-1, 0]."""
        if self.cfg.kind == "distributional":
            return expected_value(outputs, self.supports)
        return outputs[:, 0].clamp(-1.0, 0.0)

    def trainable_parameter_count(self) -> int:
        return sum(p.numel() for p in self.parameters() if p.requires_grad)
