"""Frozen V-JEPA 2 encoder: token layout, E_pair, input validation and local-weights loading."""

import json

import pytest
import torch
from transformers import VJEPA2Model

from pave_core.models import VJEPA2EncoderConfig, frozen_encoder


def _images(cfg: VJEPA2EncoderConfig, batch: int = 2, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.randint(0, 256, (batch, cfg.crop_size, cfg.crop_size, 3), dtype=torch.uint8, generator=g)


@pytest.fixture
def encoder():
    torch.manual_seed(0)
    return frozen_encoder(VJEPA2EncoderConfig())


def test_current_tokens_are_unpooled_global_then_wrist(encoder):
    cfg = encoder.cfg
    agentview, wrist = _images(cfg, seed=1), _images(cfg, seed=2)
    tokens = encoder.encode_current(agentview, wrist)
    assert tokens.shape == (2, cfg.num_visual_tokens, cfg.hidden_size)
    n = cfg.tokens_per_view
    torch.testing.assert_close(tokens[:, :n], encoder.encode_current(agentview, agentview)[:, :n])
    torch.testing.assert_close(tokens[:, n:], encoder.encode_current(wrist, wrist)[:, n:])
    # A single frame is the repeated two-frame clip, i.e. the pair of a frame with itself.
    torch.testing.assert_close(tokens, encoder.encode_pair((agentview, wrist), (agentview, wrist)))


def test_pair_depends_on_future_and_is_frozen(encoder):
    current = (_images(encoder.cfg, seed=1), _images(encoder.cfg, seed=2))
    future = (_images(encoder.cfg, seed=3), _images(encoder.cfg, seed=4))
    pair = encoder.encode_pair(current, future)
    assert pair.shape == (2, encoder.cfg.num_visual_tokens, encoder.cfg.hidden_size)
    assert not torch.allclose(pair, encoder.encode_current(*current))
    assert not pair.requires_grad and not any(p.requires_grad for p in encoder.parameters())
    encoder.train()
    assert not encoder.training and not encoder.vit.training


def test_image_size_must_equal_crop_size(encoder):
    small = torch.zeros(1, 48, 48, 3, dtype=torch.uint8)
    with pytest.raises(ValueError, match="crop_size"):
        encoder.encode_current(small, small)
    with pytest.raises(ValueError, match="uint8"):
        encoder.encode_current(torch.zeros(1, 64, 64, 3), torch.zeros(1, 64, 64, 3))


def test_loads_local_vjepa2_weights(tmp_path):
    cfg = VJEPA2EncoderConfig()
    torch.manual_seed(5)
    reference = VJEPA2Model(cfg.to_hf())
    reference.save_pretrained(tmp_path)
    encoder = frozen_encoder(cfg.model_copy(update={"pretrained_path": str(tmp_path)}))
    images = _images(cfg)
    clip = torch.stack([images, images], 1).permute(0, 1, 4, 2, 3).float() / 255.0
    clip = (clip - encoder.mean) / encoder.std
    expected = reference.get_vision_features(clip)
    torch.testing.assert_close(encoder.encode_current(images, images)[:, : cfg.tokens_per_view], expected)


def test_local_weights_run_at_the_configured_crop_size(tmp_path):
    VJEPA2Model(VJEPA2EncoderConfig(crop_size=32).to_hf()).save_pretrained(tmp_path)
    encoder = frozen_encoder(VJEPA2EncoderConfig(pretrained_path=str(tmp_path)))
    assert encoder.vit.layer[0].attention.grid_size == 64 // VJEPA2EncoderConfig().patch_size  # 64 px grid, not 32


def test_local_weights_with_other_sizes_are_refused(tmp_path):
    VJEPA2Model(VJEPA2EncoderConfig(hidden_size=32).to_hf()).save_pretrained(tmp_path)
    with pytest.raises(ValueError, match="hidden_size"):
        frozen_encoder(VJEPA2EncoderConfig(pretrained_path=str(tmp_path)))


@pytest.mark.parametrize(
    "extra",
    [
        {"_name_or_path": "facebook/vjepa2_1-vitl-384"},
        {"use_rope_interleave": True},
        {"architectures": ["VJEPA2.1Model"]},
    ],
)
def test_vjepa2_1_is_refused(tmp_path, extra):
    config = VJEPA2EncoderConfig().to_hf().to_dict() | extra
    (tmp_path / "config.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match="2.1"):
        frozen_encoder(VJEPA2EncoderConfig(pretrained_path=str(tmp_path)))


# sha256 of the safetensors of the default encoder drawn from model.init_seed 0, and of the whole
# tiny actor drawn from seeds (0, 0), as the code before the encoder family wrote them: the
# random-init V-JEPA 2 path must keep its weights (and so every cached feature) byte for byte.
DEFAULT_ENCODER_SHA256 = "fa227cfbbd3623b1a356b3984e2e8d9e22dbc8ce0b6b1b5bcc5d1d9ae3dba8c1"
DEFAULT_ACTOR_SHA256 = "6303e3852dabff4d486799439d8278cf0e23aade89923998282719e078597388"


def test_the_random_init_default_keeps_its_weights_and_features(tmp_path):
    from pave_core.artifacts import sha256_file
    from pave_core.features import build_encoder, save_encoder
    from pave_core.models import ActorConfig, WorldActionActor, save_actor
    from pave_core.models.seeding import ActorSeeds

    encoder = build_encoder(ActorConfig.tiny().encoder, init_seed=0)
    save_encoder(encoder, tmp_path / "encoder.safetensors")
    assert sha256_file(tmp_path / "encoder.safetensors") == DEFAULT_ENCODER_SHA256
    save_actor(WorldActionActor(ActorConfig.tiny(), seeds=ActorSeeds(0, 0)), tmp_path / "actor")
    assert sha256_file(tmp_path / "actor" / "model.safetensors") == DEFAULT_ACTOR_SHA256
    # the features are VJEPA2Model's own, computed as before the family: exactly, not approximately
    reference = VJEPA2Model(ActorConfig.tiny().encoder.to_hf())
    reference.encoder.load_state_dict(encoder.vit.state_dict())
    first, second = _images(encoder.cfg, seed=1), _images(encoder.cfg, seed=2)
    mean, std = torch.tensor([0.485, 0.456, 0.406]).view(1, 1, 3, 1, 1), torch.tensor([0.229, 0.224, 0.225]).view(1, 1, 3, 1, 1)
    clip = (torch.stack([first, second], 1).permute(0, 1, 4, 2, 3).float() / 255.0 - mean) / std
    with torch.no_grad():
        expected = reference.eval().get_vision_features(clip)
    assert torch.equal(encoder.encode_pair((first, first), (second, second))[:, :16], expected)
