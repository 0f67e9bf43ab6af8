"""Write the V-JEPA 2.1 parity fixture (tests/models/data/vjepa2_1_parity.npz): the reference ViT's
outputs on fixed weights and inputs, for configs the test rebuilds with our module
(pave_core/models/encoders/vjepa2_1.py) and compares within 1e-5.

Run once, by hand, against a checkout of the reference (facebookresearch/vjepa2 or a fork carrying
``app/vjepa_2_1`` whole):

    python scripts/vjepa2_1_parity.py --reference PATH/TO/vjepa2 --commit SHA

The reference imports timm and einops at module level; neither is used on the encoder's inference
path (drop path is off, einops serves the audio patch embedding), so stand-ins that raise do.
The tests never need the reference: they load the fixture and ``fixed_weights`` from here.
"""

from __future__ import annotations

import json
import sys
from functools import partial
from pathlib import Path

import numpy as np
import torch

FIXTURE = Path(__file__).resolve().parents[1] / "tests" / "models" / "data" / "vjepa2_1_parity.npz"
# name -> (image side, patch, width, depth, heads). The reference builds only depths with four
# hierarchical outputs (12, 24, 40, 48); the ViT-L shape is Table 1's encoder at a 2 x 2 grid.
CONFIGS = {
    "tiny": (32, 16, 64, 12, 4),
    "tiny-p14": (42, 14, 48, 12, 4),
    "vit-large": (32, 16, 1024, 24, 16),
}
WEIGHT_SEED, INPUT_SEED, BATCH = 0, 1, 2


def fixed_weights(shapes: dict[str, tuple[int, ...]], seed: int = WEIGHT_SEED) -> dict[str, torch.Tensor]:
    """Deterministic weights for a state dict's names and shapes (sorted by name, one generator):
    N(0, 0.02^2) everywhere, layer-norm gains around 1 (1 + N(0, 0.1^2)), so that activations stay of
    order one through every block and the comparison sees every path."""
    generator = torch.Generator().manual_seed(seed)
    weights = {}
    for name in sorted(shapes):
        value = torch.randn(shapes[name], generator=generator) * 0.02
        if "norm" in name and name.endswith(".weight"):
            value = 1.0 + 5.0 * value
        weights[name] = value
    return weights


def fixed_inputs(side: int, seed: int = INPUT_SEED) -> dict[str, torch.Tensor]:
    """Normalised float inputs (B, 3, T, H, W): one frame (the image path) and a two-frame clip."""
    generator = torch.Generator().manual_seed(seed)
    return {"image": torch.randn(BATCH, 3, 1, side, side, generator=generator),
            "video": torch.randn(BATCH, 3, 2, side, side, generator=generator)}


def _reference_vit(reference: Path, side: int, patch: int, width: int, depth: int, heads: int) -> torch.nn.Module:
    sys.path.insert(0, str(reference))
    from app.vjepa_2_1.models.vision_transformer import VisionTransformer

    # as src/hub/backbones.py builds the released 2.1 encoders
    return VisionTransformer(img_size=(side, side), patch_size=patch, num_frames=64, tubelet_size=2, embed_dim=width,
                             depth=depth, num_heads=heads, mlp_ratio=4.0, qkv_bias=True,
                             norm_layer=partial(torch.nn.LayerNorm, eps=1e-6), use_sdpa=True, uniform_power=False,
                             use_rope=True, img_temporal_dim_size=1, interpolate_rope=True).eval()


def main(argv: list[str] | None = None) -> None:
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reference", type=Path, required=True, help="checkout holding app/vjepa_2_1")
    parser.add_argument("--commit", required=True, help="the reference commit, recorded in the fixture")
    parser.add_argument("--out", type=Path, default=FIXTURE)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    arrays: dict[str, np.ndarray] = {}
    layouts = {}
    for name, (side, patch, width, depth, heads) in CONFIGS.items():
        vit = _reference_vit(args.reference, side, patch, width, depth, heads)
        shapes = {key: tuple(value.shape) for key, value in vit.state_dict().items()}
        vit.load_state_dict(fixed_weights(shapes), strict=True)
        layouts[name] = {key: list(shape) for key, shape in sorted(shapes.items())}
        with torch.no_grad():
            for path, clip in fixed_inputs(side).items():
                arrays[f"{name}/{path}"] = vit(clip).numpy()
        print(f"{name}: {sum(np.prod(s) for s in shapes.values()):,} parameters, outputs "
              f"{arrays[f'{name}/image'].shape} / {arrays[f'{name}/video'].shape}")
    meta = {"reference": "facebookresearch/vjepa2 app/vjepa_2_1/models/vision_transformer.py",
            "commit": args.commit, "torch": torch.__version__, "configs": CONFIGS, "state_dict": layouts}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, meta=np.array(json.dumps(meta)), **arrays)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
