"""Frozen V-JEPA 2.1 visual encoder E and the paired transition target E_pair (paper eq. 4), the
paper's own encoder (Table 1, section 3.1).

Our own code of the ViT of the reference implementation (facebookresearch/vjepa2,
``app/vjepa_2_1/models/vision_transformer.py``, commit 45d025f6), built as the released encoders are
(``src/hub/backbones.py``: ``use_rope=True``, ``interpolate_rope=True``, ``img_temporal_dim_size=1``,
GELU MLPs, no absolute position embedding), with the state-dict names of the released checkpoints
so that their ``.pt`` files load strictly. tests/models/test_vjepa2_1.py pins its outputs against
the reference's on fixed weights and inputs.

What 2.1 adds to V-JEPA 2, and why it matters here: a separate image path (one-frame tubelets and
an image modality embedding) beside the video path (two-frame tubelets, a video modality
embedding), and RoPE rows / columns interpolated to the grid the models were trained at. E(o_t), a
single frame, takes the image path; E_pair, a two-frame clip, the video path, exactly one tubelet.
"""

from __future__ import annotations

import math
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from pave_core.models.config import VJEPA21EncoderConfig
from pave_core.models.encoders.base import FrozenVisualEncoder, Views

# The reference's layer norms use eps 1e-6 (vit_large & co.), its RoPE base frequency is 10,000.
_NORM_EPS = 1e-6
_ROPE_BASE = 10_000.0
# Every reference depth (12, 24, 40, 48) has four hierarchical outputs, each with its own layer norm;
# the last one normalises the encoder's output, the others serve distillation only.
_HIERARCHICAL_NORMS = 4
# Where a released checkpoint keeps its encoder, in the order the hub's builders take them: the EMA
# (target) encoder is the frozen E_tgt of eq. 4.
CHECKPOINT_ENCODER_KEYS = ("ema_encoder", "target_encoder", "encoder")
# Prefixes the training wrappers add to every key (DDP's module., the multi-head backbone.).
_KEY_PREFIXES = ("module.", "backbone.")


def rope_rotate(x: Tensor, positions: Tensor) -> Tensor:
    """Rotary position encoding of one axis: x (..., N, D), D even, rotated pairwise (dims 2j, 2j + 1)
    by positions (N,) times the frequencies 10000^(-j / (D / 2)), j < D / 2."""
    half = x.shape[-1] // 2
    frequencies = 1.0 / _ROPE_BASE ** (torch.arange(half, dtype=x.dtype, device=x.device) / half)
    angles = (positions.to(x.dtype)[:, None] * frequencies).repeat_interleave(2, dim=-1)
    even, odd = x.unflatten(-1, (-1, 2)).unbind(-1)
    rotated = torch.stack((-odd, even), dim=-1).flatten(-2)
    return x * angles.cos() + rotated * angles.sin()


def grid_positions(frames: int, side: int, rope_grid: int) -> Tensor:
    """(3, frames * side * side) positions of the tokens of a (frames, side, side) grid in row-major
    order: frame, row and column, the row and column interpolated onto a rope_grid-sided grid."""
    index = torch.arange(frames * side * side)
    per_frame = side * side
    frame, within = index // per_frame, index % per_frame
    row, column = within // side, within % side
    return torch.stack([frame.float(), row.float() * (rope_grid - 1) / (side - 1),
                        column.float() * (rope_grid - 1) / (side - 1)])


class RoPESelfAttention(nn.Module):
    """Multi-head self-attention whose queries and keys are rotated by frame, row and column, each on
    its own third of the head (rounded down to an even width); what remains of the head is left as is."""

    def __init__(self, dim: int, num_heads: int) -> None:
        super().__init__()
        self.num_heads = num_heads
        self.axis_dim = 2 * ((dim // num_heads) // 3 // 2)
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def _rotate(self, x: Tensor, positions: Tensor) -> Tensor:
        width = self.axis_dim
        parts = [rope_rotate(x[..., i * width:(i + 1) * width], positions[i]) for i in range(3)]
        return torch.cat([*parts, x[..., 3 * width:]], dim=-1)

    def forward(self, x: Tensor, positions: Tensor) -> Tensor:
        batch, tokens, dim = x.shape
        q, k, v = self.qkv(x).unflatten(-1, (3, self.num_heads, -1)).permute(2, 0, 3, 1, 4)
        out = F.scaled_dot_product_attention(self._rotate(q, positions), self._rotate(k, positions), v)
        return self.proj(out.transpose(1, 2).reshape(batch, tokens, dim))


class _MLP(nn.Module):
    def __init__(self, dim: int, hidden: int) -> None:
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: Tensor) -> Tensor:
        return self.fc2(self.act(self.fc1(x)))


class _Block(nn.Module):
    def __init__(self, dim: int, num_heads: int, mlp_ratio: float) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=_NORM_EPS)
        self.attn = RoPESelfAttention(dim, num_heads)
        self.norm2 = nn.LayerNorm(dim, eps=_NORM_EPS)
        self.mlp = _MLP(dim, int(dim * mlp_ratio))

    def forward(self, x: Tensor, positions: Tensor) -> Tensor:
        x = x + self.attn(self.norm1(x), positions)
        return x + self.mlp(self.norm2(x))


class _TubeletEmbed(nn.Module):
    """(B, 3, T, H, W) -> (B, T / tubelet * H / p * W / p, dim) tokens, row-major per frame."""

    def __init__(self, dim: int, patch: int, tubelet: int) -> None:
        super().__init__()
        self.proj = nn.Conv3d(3, dim, kernel_size=(tubelet, patch, patch), stride=(tubelet, patch, patch))

    def forward(self, clip: Tensor) -> Tensor:
        return self.proj(clip).flatten(2).transpose(1, 2)


class VJEPA21ViT(nn.Module):
    """The V-JEPA 2.1 encoder: a one-frame input takes the image path, a two-frame clip the video path."""

    def __init__(self, cfg: VJEPA21EncoderConfig) -> None:
        super().__init__()
        dim = cfg.hidden_size
        self.cfg = cfg
        self.patch_embed = _TubeletEmbed(dim, cfg.patch_size, tubelet=2)
        self.patch_embed_img = _TubeletEmbed(dim, cfg.patch_size, tubelet=1)
        self.img_mod_embed = nn.Parameter(torch.zeros(1, 1, dim))
        self.video_mod_embed = nn.Parameter(torch.zeros(1, 1, dim))
        self.blocks = nn.ModuleList(_Block(dim, cfg.num_attention_heads, cfg.mlp_ratio)
                                    for _ in range(cfg.num_hidden_layers))
        self.norms_block = nn.ModuleList(nn.LayerNorm(dim, eps=_NORM_EPS) for _ in range(_HIERARCHICAL_NORMS))
        self._init_weights()

    def _init_weights(self) -> None:
        """The reference's random init (its ``init_type="default"``), so that a random 2.1 encoder is an
        untrained 2.1, not torch's defaults: truncated normal weights of std 0.02, zero biases, each
        block's output projections scaled down by sqrt(2 * depth), modality embeddings near zero."""
        for module in self.modules():
            if isinstance(module, (nn.Linear, nn.Conv3d)):
                nn.init.trunc_normal_(module.weight, std=0.02, a=-2.0, b=2.0)
                nn.init.zeros_(module.bias)
        with torch.no_grad():
            for depth, block in enumerate(self.blocks, start=1):
                block.attn.proj.weight.div_(math.sqrt(2.0 * depth))
                block.mlp.fc2.weight.div_(math.sqrt(2.0 * depth))
        nn.init.normal_(self.img_mod_embed, std=1e-6)
        nn.init.normal_(self.video_mod_embed, std=1e-6)

    def forward(self, clip: Tensor) -> Tensor:
        """Normalised float (B, 3, T, H, W), T = 1 (image) or 2 (one video tubelet) -> (B, N, dim)."""
        frames, side = clip.shape[2], clip.shape[-1] // self.cfg.patch_size
        if frames == 1:
            x = self.patch_embed_img(clip) + self.img_mod_embed
        elif frames == 2:
            x = self.patch_embed(clip) + self.video_mod_embed
        else:
            raise ValueError(f"expected one frame or a two-frame clip, got {frames} frames")
        positions = grid_positions(1, side, self.cfg.rope_grid).to(x.device)
        for block in self.blocks:
            x = block(x, positions)
        return self.norms_block[-1](x)


def released_encoder_state(checkpoint: str | Path) -> dict[str, Tensor]:
    """The encoder state of a released V-JEPA 2.1 ``.pt`` checkpoint, its keys without the training
    wrappers' prefixes."""
    path = Path(checkpoint)
    if not path.is_file():
        raise FileNotFoundError(f"no V-JEPA 2.1 checkpoint file {path} (model.encoder_path names the released .pt)")
    try:
        raw = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
    except Exception as err:  # a folder's file, a truncated download, a pickle of other objects
        raise ValueError(f"{path} is not a torch checkpoint that loads without code ({type(err).__name__}: {err})") from None
    key = next((k for k in CHECKPOINT_ENCODER_KEYS if isinstance(raw, dict) and k in raw), None)
    if key is None:
        found = ", ".join(map(str, raw)) if isinstance(raw, dict) else type(raw).__name__
        raise ValueError(f"{path} holds no encoder state (found {found}; expected one of "
                         f"{', '.join(CHECKPOINT_ENCODER_KEYS)})")
    state = {}
    for name, tensor in raw[key].items():
        while name.startswith(_KEY_PREFIXES):  # each prefix is one dot-ended segment, in either order
            name = name.split(".", 1)[1]
        state[name] = tensor
    return state


def load_released_checkpoint(vit: VJEPA21ViT, checkpoint: str | Path) -> None:
    """Load a released ``.pt`` checkpoint into ``vit`` strictly: every key and every shape as the
    config builds them, or one error that says what differs."""
    state = released_encoder_state(checkpoint)
    expected = vit.state_dict()
    if "img_mod_embed" not in state and any(name.startswith("norm.") or name == "pos_embed" for name in state):
        raise ValueError(f"{checkpoint} is a V-JEPA 2 (not 2.1) encoder: no image path or modality embeddings. "
                         "Use model.encoder=vjepa2 with its transformers folder.")
    missing, unexpected = sorted(expected.keys() - state.keys()), sorted(state.keys() - expected.keys())
    if missing or unexpected:
        def listing(names: list[str]) -> str:
            return ", ".join(names[:4]) + (f" and {len(names) - 4} more" if len(names) > 4 else "")
        parts = ([f"missing {len(missing)} keys ({listing(missing)})"] if missing else []) + (
            [f"{len(unexpected)} keys the config has no place for ({listing(unexpected)})"] if unexpected else [])
        raise ValueError(f"{checkpoint} does not match the V-JEPA 2.1 encoder config: {'; '.join(parts)}")
    wrong = [f"{name}: checkpoint {tuple(state[name].shape)}, config {tuple(tensor.shape)}"
             for name, tensor in expected.items() if state[name].shape != tensor.shape]
    if wrong:
        raise ValueError(f"{checkpoint} has other sizes than the encoder config ({'; '.join(wrong[:3])}"
                         f"{f'; and {len(wrong) - 3} more' if len(wrong) > 3 else ''})")
    vit.load_state_dict(state, strict=True)


class VJEPA21Encoder(FrozenVisualEncoder):
    """Frozen V-JEPA 2.1 ViT: per-view unpooled patch tokens, global view first, then wrist."""

    def __init__(self, cfg: VJEPA21EncoderConfig, load_pretrained: bool = True) -> None:
        super().__init__(cfg)
        self.vit = VJEPA21ViT(cfg)
        if cfg.pretrained_path is not None and load_pretrained:
            load_released_checkpoint(self.vit, cfg.pretrained_path)
        self._freeze()

    @torch.no_grad()
    def _encode_views(self, *frames: Views) -> Tensor:
        """One clip per view of ``frames`` (one frame: the image path; two: one tubelet), the views'
        grids side by side: (B, N_v, d_v)."""
        batch = frames[0][0].shape[0]
        clips = []
        for view in range(2):
            self.check_views(*(frame[view] for frame in frames))
            stacked = torch.stack([frame[view] for frame in frames], dim=1)  # (B, T, H, W, 3)
            clips.append(self.normalise(stacked.permute(0, 1, 4, 2, 3)).transpose(1, 2))  # (B, 3, T, H, W)
        tokens = self.vit(torch.cat(clips))
        return torch.cat(tokens.split(batch, dim=0), dim=1)

    def encode_current(self, agentview: Tensor, wrist: Tensor) -> Tensor:
        """E(o_t): each view's single frame through 2.1's image path."""
        return self._encode_views((agentview, wrist))

    def encode_pair(self, current: Views, future: Views) -> Tensor:
        """E_pair(o_t, o_h), paper eq. 4: Concat_v E_tgt(Stack_time(I_t^v, I_h^v)), one tubelet per view."""
        return self._encode_views(current, future)
