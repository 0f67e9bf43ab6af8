import torch

from pave_core.models import WorldActionActor, tokenize_prompts


def test_blind_control_ignores_the_images(config, tokenizer):
    torch.manual_seed(0)
    actor = WorldActionActor(config.model_copy(update={"use_vision": False}), load_pretrained=False).eval()
    with torch.no_grad():  # the DiT's zero-initialised output layer would make every chunk pure noise
        for parameter in actor.action_expert.parameters():
            parameter.add_(torch.randn_like(parameter) * 0.05)
    ids, mask = tokenize_prompts(tokenizer, ["lift the red cube"], ["positive"])
    size = config.encoder.crop_size
    proprio, noise = torch.randn(1, config.proprio_dim), torch.randn(1, config.chunk_size, config.action_dim)
    chunks = [actor.act(torch.full((1, size, size, 3), value, dtype=torch.uint8),
                        torch.randint(0, 256, (1, size, size, 3), dtype=torch.uint8), proprio, ids, mask, noise=noise)
              for value in (0, 255)]
    torch.testing.assert_close(chunks[0], chunks[1])
    seeing = WorldActionActor(config, load_pretrained=False).eval()
    seeing.load_state_dict(actor.state_dict(), strict=False)
    images = [torch.full((1, size, size, 3), v, dtype=torch.uint8) for v in (0, 255)]
    assert not torch.allclose(*(seeing.act(i, i, proprio, ids, mask, noise=noise) for i in images))
