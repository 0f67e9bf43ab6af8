"""V-JEPA 2.1 encoder: parity with the reference ViT (a fixture made once from it), E and E_pair as
eq. 4 defines them, the released checkpoint layout and every refusal."""

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from pave_core.models import VJEPA21EncoderConfig, frozen_encoder
from pave_core.models.encoders.vjepa2_1 import VJEPA21ViT, grid_positions, rope_rotate

_SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "vjepa2_1_parity.py"
_spec = importlib.util.spec_from_file_location("vjepa2_1_parity", _SCRIPT)
parity = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(parity)


@pytest.fixture(scope="module")
def fixture():
    data = np.load(parity.FIXTURE)
    return json.loads(str(data["meta"])), data


def _our_vit(config: tuple[int, ...]) -> VJEPA21ViT:
    side, patch, width, depth, heads = config
    cfg = VJEPA21EncoderConfig(crop_size=side, patch_size=patch, hidden_size=width, num_hidden_layers=depth,
                               num_attention_heads=heads)
    with torch.device("meta"):  # the ViT-L shape's 305M parameters are drawn once, by fixed_weights
        vit = VJEPA21ViT(cfg)
    shapes = {name: tuple(value.shape) for name, value in vit.state_dict().items()}
    vit.load_state_dict(parity.fixed_weights(shapes), strict=True, assign=True)
    return vit.eval()


@pytest.mark.parametrize("name", list(parity.CONFIGS))
def test_outputs_match_the_reference_vit(fixture, name):
    meta, data = fixture
    assert len(meta["commit"]) == 40 and meta["configs"][name] == list(parity.CONFIGS[name])
    vit = _our_vit(parity.CONFIGS[name])
    # the released layout: the reference module's names and shapes, which its checkpoints load into strictly
    assert {k: list(v.shape) for k, v in vit.state_dict().items()} == meta["state_dict"][name]
    with torch.no_grad():
        for path, clip in parity.fixed_inputs(parity.CONFIGS[name][0]).items():
            ours = vit(clip).numpy()
            reference = data[f"{name}/{path}"]
            assert ours.shape == reference.shape
            assert np.abs(ours - reference).max() < 1e-5, (name, path, np.abs(ours - reference).max())


def test_rope_rotates_pairs_by_position_times_frequency():
    # D = 4: frequencies 1 and 10000^-0.5 = 0.01; position 2 turns pair 0 by 2 rad and pair 1 by 0.02 rad
    x = torch.tensor([[1.0, 0.0, 0.0, 1.0]])
    out = rope_rotate(x, torch.tensor([2.0]))
    expected = torch.tensor([[math.cos(2.0), math.sin(2.0), -math.sin(0.02), math.cos(0.02)]])
    torch.testing.assert_close(out, expected)
    torch.testing.assert_close(rope_rotate(x, torch.tensor([0.0])), x)


def test_grid_positions_interpolate_rows_and_columns_to_the_trained_grid():
    # a 4 x 4 grid on 16 px patches: rows and columns 0..3 spread over the trained grid's 0..15
    frame, row, column = grid_positions(1, 4, 16)
    assert frame.tolist() == [0.0] * 16
    assert row.tolist() == [0.0] * 4 + [5.0] * 4 + [10.0] * 4 + [15.0] * 4
    assert column.tolist() == [0.0, 5.0, 10.0, 15.0] * 4


def _images(side: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.randint(0, 256, (2, side, side, 3), dtype=torch.uint8, generator=g)


@pytest.fixture
def encoder():
    torch.manual_seed(0)
    return frozen_encoder(VJEPA21EncoderConfig())


def test_current_is_the_image_path_and_pair_the_video_tubelet(encoder):
    cfg = encoder.cfg
    current, future = (_images(64, 1), _images(64, 2)), (_images(64, 3), _images(64, 4))
    tokens = encoder.encode_current(*current)
    assert tokens.shape == (2, cfg.num_visual_tokens, cfg.hidden_size) == (2, 32, 64)
    # eq. 4: per view, Stack_time(I_t, I_h) through the encoder, global grid then wrist grid, unpooled
    pair = encoder.encode_pair(current, future)
    for view in range(2):
        clip = encoder.normalise(torch.stack([current[view], future[view]], 1).permute(0, 1, 4, 2, 3)).transpose(1, 2)
        torch.testing.assert_close(pair[:, view * 16:(view + 1) * 16], encoder.vit(clip))
        image = encoder.normalise(current[view].permute(0, 3, 1, 2)).unsqueeze(2)
        torch.testing.assert_close(tokens[:, view * 16:(view + 1) * 16], encoder.vit(image))
    # 2.1 encodes a single frame through its image path, not as a repeated clip: E_pair(o, o) is
    # eq. 4's clip of the frame with itself, which the paper does not equate with E(o)
    same = encoder.encode_pair(current, current)
    assert not torch.allclose(same, tokens)
    assert not torch.allclose(pair, same)
    assert not any(p.requires_grad for p in encoder.parameters())
    encoder.train()
    assert not encoder.training and not encoder.vit.training


def test_paper_sizes_and_counts():
    from pave_core.models.config import encoder_preset

    cfg = encoder_preset("paper", "vjepa2_1")
    assert (cfg.crop_size, cfg.patch_size, cfg.hidden_size) == (384, 16, 1024)
    assert cfg.tokens_per_view == 576 and cfg.num_visual_tokens == 1152
    with torch.device("meta"):
        vit = VJEPA21ViT(cfg)
    # per block: qkv 1024 x 3072 + 3072, proj 1024^2 + 1024, fc1 1024 x 4096 + 4096, fc2 4096 x 1024
    # + 1024, two layer norms 4 x 1024 = 12,596,224; x 24 = 302,309,376. Video and image patch
    # embeddings 3 x 2 x 16^2 x 1024 + 1024 and 3 x 16^2 x 1024 + 1024, four output norms, two
    # modality embeddings: 2,371,584.
    assert sum(p.numel() for p in vit.parameters()) == 304_680_960


def _released(vit: VJEPA21ViT, path: Path, key: str = "ema_encoder", edit=None) -> Path:
    state = {f"module.backbone.{name}": value for name, value in vit.state_dict().items()}
    if edit is not None:
        edit(state)
    torch.save({key: state, "predictor": {}, "epoch": 3}, path)
    return path


def test_a_released_checkpoint_loads_strictly_and_gives_the_same_features(tmp_path):
    cfg = VJEPA21EncoderConfig()
    torch.manual_seed(7)
    source = frozen_encoder(cfg)
    checkpoint = _released(source.vit, tmp_path / "vjepa2_1_vitl_dist_vitG_384.pt")
    torch.manual_seed(8)  # another random init, overwritten by the checkpoint
    loaded = frozen_encoder(cfg.model_copy(update={"pretrained_path": str(checkpoint)}))
    current, future = (_images(64, 1), _images(64, 2)), (_images(64, 3), _images(64, 4))
    torch.testing.assert_close(loaded.encode_current(*current), source.encode_current(*current), rtol=0, atol=0)
    torch.testing.assert_close(loaded.encode_pair(current, future), source.encode_pair(current, future), rtol=0, atol=0)


@pytest.mark.parametrize(("edit", "key", "message"), [
    (None, "optimizer", "holds no encoder state"),
    (lambda s: s.pop("module.backbone.blocks.1.mlp.fc2.bias"), "ema_encoder", "missing 1 keys .*blocks.1.mlp.fc2.bias"),
    (lambda s: s.update({"module.backbone.pos_embed": torch.zeros(1)}), "ema_encoder",
     "1 keys the config has no place for .*pos_embed"),
    (lambda s: [s.pop(k) for k in list(s) if "img" in k or "norms_block" in k] and s.update(
        {"module.backbone.norm.weight": torch.ones(64)}), "target_encoder", "V-JEPA 2 \\(not 2.1\\)"),
])
def test_a_checkpoint_that_does_not_fit_is_refused_in_one_line(tmp_path, edit, key, message):
    cfg = VJEPA21EncoderConfig()
    checkpoint = _released(frozen_encoder(cfg).vit, tmp_path / "bad.pt", key=key, edit=edit)
    with pytest.raises(ValueError, match=message) as err:
        frozen_encoder(cfg.model_copy(update={"pretrained_path": str(checkpoint)}))
    assert "\n" not in str(err.value) and str(checkpoint) in str(err.value)


def test_a_checkpoint_of_another_size_is_refused(tmp_path):
    wide = VJEPA21EncoderConfig(hidden_size=96)
    checkpoint = _released(frozen_encoder(wide).vit, tmp_path / "wide.pt")
    with pytest.raises(ValueError, match=r"other sizes .*patch_embed.proj.weight: checkpoint \(96, 3, 2, 16, 16\), "
                                         r"config \(64, 3, 2, 16, 16\)"):
        frozen_encoder(VJEPA21EncoderConfig(pretrained_path=str(checkpoint)))


def test_not_a_checkpoint_file_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="released .pt"):
        frozen_encoder(VJEPA21EncoderConfig(pretrained_path=str(tmp_path)))
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a zip archive")
    with pytest.raises(ValueError, match="not a torch checkpoint"):
        frozen_encoder(VJEPA21EncoderConfig(pretrained_path=str(junk)))


@pytest.mark.parametrize(("fields", "message"), [
    ({"patch_size": 8}, "14 or 16 px patches"),
    ({"crop_size": 16}, "at least two patches"),
    ({"hidden_size": 20, "num_attention_heads": 4}, "heads of at least 6"),
])
def test_configs_the_reference_cannot_run_are_refused(fields, message):
    with pytest.raises(ValueError, match=message):
        VJEPA21EncoderConfig(**fields)
