"""Checkpoint round trip: identical outputs after reload, LoRA adapters included."""

import pytest
import torch

from pave_core.models import ActorConfig, load_actor, load_tokenizer, save_actor, tokenize_prompts
from pave_core.models.config import encoder_preset


@pytest.fixture(params=["vjepa2", "vjepa2_1"])
def config(request) -> ActorConfig:
    """The tiny preset with each video encoder family (the checkpoint records which)."""
    return ActorConfig.tiny().model_copy(update={"encoder": encoder_preset("tiny", request.param)})


def test_round_trip_gives_identical_outputs(tmp_path, actor, batch, config, tokenizer):
    # Move LoRA (and everything else trainable) off its init: lora_B starts at zero, so an adapter
    # that was silently re-initialised on load would otherwise go unnoticed.
    with torch.no_grad():
        for name, p in actor.named_parameters():
            if p.requires_grad:
                p.add_(0.05 * torch.randn_like(p))
    assert any("lora_B" in n and p.abs().sum() > 0 for n, p in actor.named_parameters())
    actor.eval()
    save_actor(actor, tmp_path)
    tokenizer.save_pretrained(tmp_path)  # the tokenizer may share the checkpoint directory
    reloaded = load_actor(tmp_path).eval()
    assert reloaded.config == config
    prompt = (["lift the red cube"], ["positive"])
    for a, b in zip(tokenize_prompts(tokenizer, *prompt), tokenize_prompts(load_tokenizer(tmp_path), *prompt)):
        assert a.equal(b)

    images = torch.randint(0, 256, (2, config.encoder.crop_size, config.encoder.crop_size, 3), dtype=torch.uint8)
    noise = torch.randn(2, config.chunk_size, config.action_dim)
    args = (images, images.flip(1), batch["proprio"][:2], batch["prompt_ids"][:2], batch["prompt_mask"][:2], noise)
    assert torch.equal(actor.act(*args), reloaded.act(*args))
    outputs = []
    for model in (actor, reloaded):
        torch.manual_seed(7)
        outputs.append(model.forward_train(batch))
    for key in outputs[0]:
        assert torch.equal(outputs[0][key], outputs[1][key]), key
