"""Flow-matching action expert u_theta (paper eqs. 2-3) and its Euler sampler, with optional
classifier-free guidance between the conditional and the null condition's velocity."""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn
from torch.nn import functional as F

from pave_core.models.config import ActionExpertConfig


def flow_interpolate(actions: Tensor, noise: Tensor, tau: Tensor) -> tuple[Tensor, Tensor]:
    """Paper eq. 2: x_tau = (1 - tau) * eps + tau * a and the target velocity u* = a - eps.

    tau=0 is pure noise, tau=1 the clean chunk; tau is (B,), actions and noise (B, H, A).
    """
    t = tau.view(-1, 1, 1)
    return (1.0 - t) * noise + t * actions, actions - noise


def _masked_step_errors(pred_velocity: Tensor, target_velocity: Tensor, action_mask: Tensor) -> tuple[Tensor, Tensor]:
    """m^a * ||u_theta - (a - eps)||_2^2 per step (B, H), the 7 action dims summed, and the float mask."""
    per_step = (pred_velocity - target_velocity).pow(2).sum(dim=-1)
    mask = action_mask.to(per_step.dtype)
    return per_step * mask, mask


def flow_matching_loss(pred_velocity: Tensor, target_velocity: Tensor, action_mask: Tensor,
                       total: Tensor | None = None) -> Tensor:
    """Paper eq. 3: sum(m^a * ||u_theta - (a - eps)||_2^2) / sum(m^a).

    The squared norm is taken per action step, so the 7 action dims are summed (as eq. 3 writes
    it, not averaged) and the result is normalised by the number of valid steps; action_mask is
    (B, H). A batch with no valid step gives 0 rather than NaN. ``total`` replaces sum(m^a) when
    this batch is a data-parallel shard of a global one (the global batch's sum).
    """
    errors, mask = _masked_step_errors(pred_velocity, target_velocity, action_mask)
    return errors.sum() / (mask.sum() if total is None else total).clamp(min=1.0)


def chunk_flow_matching_loss(pred_velocity: Tensor, target_velocity: Tensor, action_mask: Tensor) -> Tensor:
    """Paper eq. 3 for each chunk on its own, (B,): sum_h m^a ||u_theta - (a - eps)||^2 / sum_h m^a
    (0 for a chunk without a valid step), so that chunks can be compared one by one."""
    errors, mask = _masked_step_errors(pred_velocity, target_velocity, action_mask)
    return errors.sum(dim=1) / mask.sum(dim=1).clamp(min=1.0)


# Per block (shift, scale, gate) x (self-attention, MLP), then the output layer's (shift, scale).
TimeCondition = tuple[list[tuple[Tensor, ...]], tuple[Tensor, Tensor]]


def sinusoidal_embedding(tau: Tensor, dim: int, max_period: float = 10000.0) -> Tensor:
    """Sinusoidal features of the flow time; tau in [0, 1] is scaled by 1000 so the frequencies
    span the range DiT uses for integer diffusion steps."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, device=tau.device, dtype=torch.float32) / half)
    angles = 1000.0 * tau.float()[:, None] * freqs[None]
    return torch.cat([angles.cos(), angles.sin()], dim=-1)


def _modulate(x: Tensor, shift: Tensor, scale: Tensor) -> Tensor:
    return x * (1.0 + scale) + shift


class _DiTBlock(nn.Module):
    """Self-attention over the chunk, cross-attention to [M_t; q_t], MLP.

    adaLN-zero (DiT): the flow-time vector sets shift/scale/gate of the self-attention and MLP,
    with gates initialised to zero so every block starts as the identity. The cross-attention is
    left ungated (as in PixArt) so the context reaches the output from the first step.
    """

    def __init__(self, cfg: ActionExpertConfig) -> None:
        super().__init__()
        width = cfg.hidden_size
        self.norm_self = nn.LayerNorm(width, elementwise_affine=False)
        self.self_attn = nn.MultiheadAttention(width, cfg.num_heads, batch_first=True)
        self.norm_cross = nn.LayerNorm(width)
        self.cross_attn = nn.MultiheadAttention(width, cfg.num_heads, batch_first=True)
        self.norm_mlp = nn.LayerNorm(width, elementwise_affine=False)
        hidden = int(width * cfg.mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(width, hidden), nn.GELU(approximate="tanh"), nn.Linear(hidden, width))
        self.ada_ln = nn.Linear(width, 6 * width)
        nn.init.zeros_(self.ada_ln.weight)
        nn.init.zeros_(self.ada_ln.bias)

    def context_keys_values(self, context: Tensor) -> tuple[Tensor, Tensor]:
        """The cross-attention's keys and values of [M_t; q_t], (B, heads, P+1, d_head) each.

        They depend on the context only, so the sampler computes them once per chunk instead of
        once per Euler step. The projections are cross_attn's own packed weights (checkpoints keep
        nn.MultiheadAttention's names), applied in its sequence-first layout so that values and
        gradients are bit-identical to calling it: actors trained before this split reproduce.
        """
        keys, values = self._in_projection(context, slice(self.cross_attn.embed_dim, None)).chunk(2, dim=-1)
        return self._split_heads(keys), self._split_heads(values)

    def _in_projection(self, x: Tensor, rows: slice) -> Tensor:
        """x (B, L, width) through `rows` of cross_attn's packed in_proj -> (L, B, rows)."""
        return F.linear(x.transpose(0, 1), self.cross_attn.in_proj_weight[rows], self.cross_attn.in_proj_bias[rows])

    def _split_heads(self, x: Tensor) -> Tensor:
        """(L, B, width) -> (B, heads, L, d_head)."""
        length, batch, width = x.shape
        heads = self.cross_attn.num_heads
        return x.reshape(length, batch * heads, width // heads).transpose(0, 1).view(batch, heads, length, -1)

    def _cross_attend(self, h: Tensor, keys: Tensor, values: Tensor) -> Tensor:
        batch, length, width = h.shape
        queries = self._split_heads(self._in_projection(h, slice(None, width)))
        attended = F.scaled_dot_product_attention(queries, keys, values)
        attended = attended.permute(2, 0, 1, 3).reshape(length * batch, width)
        return self.cross_attn.out_proj(attended).view(length, batch, width).transpose(0, 1)

    def modulation(self, cond: Tensor) -> tuple[Tensor, ...]:
        """adaLN-zero shift/scale/gate of the self-attention and of the MLP, each (B, 1, width)."""
        return self.ada_ln(cond).unsqueeze(1).chunk(6, dim=-1)

    def forward(self, x: Tensor, modulation: tuple[Tensor, ...], context_kv: tuple[Tensor, Tensor]) -> Tensor:
        shift_a, scale_a, gate_a, shift_m, scale_m, gate_m = modulation
        h = _modulate(self.norm_self(x), shift_a, scale_a)
        x = x + gate_a * self.self_attn(h, h, h, need_weights=False)[0]
        x = x + self._cross_attend(self.norm_cross(x), *context_kv)
        h = _modulate(self.norm_mlp(x), shift_m, scale_m)
        return x + gate_m * self.mlp(h)


class ActionExpert(nn.Module):
    """DiT velocity field u_theta(x_tau, tau, M_t, q_t) over an (H, A) action chunk."""

    def __init__(
        self, cfg: ActionExpertConfig, chunk_size: int, action_dim: int, context_dim: int, proprio_dim: int
    ) -> None:
        super().__init__()
        width = cfg.hidden_size
        self.width = width
        self.action_in = nn.Linear(action_dim, width)
        self.step_pos = nn.Parameter(torch.randn(1, chunk_size, width) * 0.02)
        self.time_mlp = nn.Sequential(nn.Linear(width, width), nn.SiLU(), nn.Linear(width, width), nn.SiLU())
        self.context_in = nn.Linear(context_dim, width)
        self.proprio_in = nn.Linear(proprio_dim, width)
        self.blocks = nn.ModuleList(_DiTBlock(cfg) for _ in range(cfg.num_layers))
        self.norm_out = nn.LayerNorm(width, elementwise_affine=False)
        self.ada_ln_out = nn.Linear(width, 2 * width)
        self.action_out = nn.Linear(width, action_dim)
        # Zero output layers (DiT): the initial velocity is 0 and training starts from a stable point.
        for layer in (self.ada_ln_out, self.action_out):
            nn.init.zeros_(layer.weight)
            nn.init.zeros_(layer.bias)

    def context(self, placeholders: Tensor, proprio: Tensor) -> list[tuple[Tensor, Tensor]]:
        """Every block's cross-attention keys and values of [M_t; q_t]: fixed across Euler steps."""
        tokens = torch.cat([self.context_in(placeholders), self.proprio_in(proprio).unsqueeze(1)], dim=1)
        return [block.context_keys_values(tokens) for block in self.blocks]

    def time_condition(self, tau: Tensor) -> TimeCondition:
        """Every adaLN modulation at flow time tau (B,): each block's, then the output layer's."""
        # time_mlp ends in SiLU: every adaLN projection reads SiLU(c), as in DiT.
        cond = self.time_mlp(sinusoidal_embedding(tau, self.width).to(self.step_pos.dtype))
        return [block.modulation(cond) for block in self.blocks], self.ada_ln_out(cond).unsqueeze(1).chunk(2, dim=-1)

    def velocity(self, x_tau: Tensor, time_condition: TimeCondition, context: list[tuple[Tensor, Tensor]]) -> Tensor:
        """u_theta at x_tau (B,H,A) given `time_condition(tau)` and `context(M_t, q_t)` -> (B,H,A)."""
        block_modulations, (shift, scale) = time_condition
        x = self.action_in(x_tau) + self.step_pos
        for block, modulation, context_kv in zip(self.blocks, block_modulations, context):
            x = block(x, modulation, context_kv)
        return self.action_out(_modulate(self.norm_out(x), shift, scale))

    def forward(self, x_tau: Tensor, tau: Tensor, placeholders: Tensor, proprio: Tensor) -> Tensor:
        """x_tau (B,H,A), tau (B,), M_t (B,P,d_l), q_t (B,proprio) -> velocity (B,H,A)."""
        return self.velocity(x_tau, self.time_condition(tau), self.context(placeholders, proprio))


def euler_time_conditions(expert: ActionExpert, num_steps: int, batch: int = 1) -> list[TimeCondition]:
    """The time conditioning of each Euler step, tau = 0, 1/n, ..., (n-1)/n.

    It depends on the weights only, so a deployed policy computes it once, not once per chunk.
    """
    dtype, device = expert.step_pos.dtype, expert.step_pos.device
    return [expert.time_condition(torch.full((batch,), step / num_steps, device=device, dtype=dtype))
            for step in range(num_steps)]


def guided_velocity(conditional: Tensor, null: Tensor, guidance: float) -> Tensor:
    """Classifier-free guidance: v = v_null + w (v_cond - v_null). w = 1 is the conditional velocity
    (the paper's sampler), w = 0 the null condition's, w > 1 extrapolates away from null (CFGRL;
    pi*0.6's RECAP names it as an option at deployment)."""
    return null + guidance * (conditional - null)


@torch.no_grad()
def sample_actions(
    expert: ActionExpert,
    placeholders: Tensor,
    proprio: Tensor,
    num_steps: int = 4,
    noise: Tensor | None = None,
    time_conditions: list[TimeCondition] | None = None,
    null_placeholders: Tensor | None = None,
    guidance: float = 1.0,
) -> Tensor:
    """Euler integration of dx/dtau = u_theta from tau=0 (noise) to tau=1 (the action chunk).

    M_t and q_t are fixed across steps: the backbone runs once per chunk, and the action expert's
    cross-attention keys and values of them are computed once too. `time_conditions` (from
    `euler_time_conditions`, for this batch size or 1) replaces `num_steps` when given.

    Guidance (w = ``guidance`` != 1) needs the null condition's placeholders M_t^null: every Euler step
    then runs both branches as one batch of 2B and takes ``guided_velocity``. w = 1 runs the
    conditional branch alone, so its bytes are the unguided sampler's.
    """
    batch = placeholders.shape[0]
    shape = (batch, expert.step_pos.shape[1], expert.action_out.out_features)
    x = torch.randn(shape, device=placeholders.device, dtype=placeholders.dtype) if noise is None else noise
    guided = guidance != 1.0
    if guided and null_placeholders is None:
        raise ValueError(f"guidance {guidance} needs the null condition's placeholders")
    if time_conditions is None:
        time_conditions = euler_time_conditions(expert, num_steps, 2 * batch if guided else batch)
    dt = 1.0 / len(time_conditions)
    if not guided:
        context = expert.context(placeholders, proprio)
        for time_condition in time_conditions:
            x = x + dt * expert.velocity(x, time_condition, context)
        return x
    context = expert.context(torch.cat([placeholders, null_placeholders]), torch.cat([proprio, proprio]))
    for time_condition in time_conditions:
        conditional, null = expert.velocity(torch.cat([x, x]), time_condition, context).chunk(2)
        x = x + dt * guided_velocity(conditional, null, guidance)
    return x
