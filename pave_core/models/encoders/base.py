"""The one frozen-encoder interface that features.py, the actor and policy.py call, and the paired
target E_pair of single-image encoders (paper eq. 4)."""

from __future__ import annotations

import torch
from torch import Tensor, nn

# (global / agentview image, wrist image), each uint8 (B, H, W, 3).
Views = tuple[Tensor, Tensor]

# V-JEPA 2's video processor and DINOv2's image processor both normalise with the ImageNet
# statistics after scaling to [0, 1].
_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)


def pair_tokens(current: Tensor, future: Tensor) -> Tensor:
    """E_pair(o_t, o_h) of a single-image encoder (paper eq. 4): the token-wise mean of the two
    frames' grids E(o_t) and E(o_h), each (B, N_v, d_v) in the global-then-wrist order.

    V-JEPA 2 stacks the two frames into one tubelet, whose embedding is a linear map of both, and
    its E_pair(o, o) is E(o). A single-image encoder has no time axis to stack along, so the two
    frames are encoded on their own and combined per token after the encoder: the mean keeps the
    target's (N_v, d_v) shape that the predictors of eq. 6 and 11 are sized for, gives
    E_pair(o, o) = E(o) exactly, stays defined at h = t (a difference would be 0 and its cosine
    undefined), and is formed from cached per-frame tokens with no further encoder pass."""
    return (current + future) / 2


class FrozenVisualEncoder(nn.Module):
    """A frozen encoder E: uint8 views of ``cfg.crop_size`` px in, per-view unpooled token grids out,
    global view first, then wrist: (B, N_v, d_v). Never trained, always in eval mode."""

    # True for single-image encoders: E_pair is pair_tokens of two E(o) grids, so the encode stage
    # caches per-frame tokens only and forms each target when training gathers it.
    frame_wise = False

    def __init__(self, cfg) -> None:
        super().__init__()
        self.cfg = cfg
        # (3, 1, 1) broadcasts over (..., 3, H, W): frames and two-frame clips alike
        self.register_buffer("mean", torch.tensor(_IMAGENET_MEAN).view(3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(_IMAGENET_STD).view(3, 1, 1), persistent=False)

    def _freeze(self) -> None:
        self.requires_grad_(False)
        self.eval()

    def train(self, mode: bool = True) -> FrozenVisualEncoder:
        # Frozen means frozen: an outer actor.train() must not switch on drop-path / dropout here.
        return super().train(False)

    def check_views(self, *images: Tensor) -> None:
        for image in images:
            if image.dtype != torch.uint8 or image.ndim != 4 or image.shape[-1] != 3:
                raise ValueError(f"expected uint8 images of shape (B, H, W, 3), got {image.dtype} {tuple(image.shape)}")
            if image.shape[1] != self.cfg.crop_size or image.shape[2] != self.cfg.crop_size:
                raise ValueError(
                    f"image size {tuple(image.shape[1:3])} differs from the encoder's crop_size "
                    f"{self.cfg.crop_size} (its grid and position embeddings are laid out for that side). "
                    "Resize the images or set the encoder config's crop_size."
                )

    def normalise(self, pixels: Tensor) -> Tensor:
        """uint8 (..., 3, H, W) -> float, ImageNet-normalised."""
        return (pixels.to(self.mean.dtype) / 255.0 - self.mean) / self.std

    def encode_current(self, agentview: Tensor, wrist: Tensor) -> Tensor:
        """E(o_t): (B, N_v, d_v)."""
        raise NotImplementedError

    def encode_pair(self, current: Views, future: Views) -> Tensor:
        """E_pair(o_t, o_h), paper eq. 4: (B, N_v, d_v)."""
        raise NotImplementedError


class FrameEncoder(FrozenVisualEncoder):
    """A single-image encoder: every view of every frame is encoded on its own (``encode_frames``),
    and E_pair is ``pair_tokens`` of the two frames' grids."""

    frame_wise = True

    def encode_frames(self, pixels: Tensor) -> Tensor:
        """Normalised float frames (B, 3, crop, crop) -> one view's grid (B, tokens_per_view, d_v)."""
        raise NotImplementedError

    @torch.no_grad()
    def encode_current(self, agentview: Tensor, wrist: Tensor) -> Tensor:
        """E(o_t): both views in one forward pass, then the global grid and the wrist grid side by side."""
        self.check_views(agentview, wrist)
        batch = agentview.shape[0]
        tokens = self.encode_frames(self.normalise(torch.cat([agentview, wrist]).permute(0, 3, 1, 2)))
        return torch.cat(tokens.split(batch, dim=0), dim=1)

    def encode_pair(self, current: Views, future: Views) -> Tensor:
        return pair_tokens(self.encode_current(*current), self.encode_current(*future))
