"""The action expert's cross-attention keys/values are computed once per chunk and a deployed
policy's flow-time conditioning once at load; these tests pin that this changes no number, in
training (values and gradients) or in the Euler sampler."""

import pytest
import torch

from pave_core.models import ActionExpert, euler_time_conditions, sample_actions
from pave_core.models.config import ActionExpertConfig

BATCH, PLACEHOLDERS, CONTEXT_DIM, PROPRIO_DIM = 3, 5, 24, 9


@pytest.fixture
def expert() -> ActionExpert:
    torch.manual_seed(0)
    expert = ActionExpert(ActionExpertConfig(num_layers=2, hidden_size=32, num_heads=4), 20, 7, CONTEXT_DIM, PROPRIO_DIM)
    with torch.no_grad():  # adaLN-zero and the zero output layer would make every output 0
        for parameter in expert.parameters():
            parameter.add_(torch.randn_like(parameter) * 0.1)
    return expert


def test_cross_attention_is_bit_identical_to_multihead_attention(expert):
    block = expert.blocks[0]
    h = torch.randn(BATCH, 20, 32, requires_grad=True)
    context = torch.randn(BATCH, PLACEHOLDERS + 1, 32, requires_grad=True)
    reference = block.cross_attn(h, context, context, need_weights=False)[0]
    split = block._cross_attend(h, *block.context_keys_values(context))
    assert torch.equal(split, reference)

    weights = (block.cross_attn.in_proj_weight, block.cross_attn.out_proj.weight, h, context)
    reference_grads = torch.autograd.grad(reference.square().sum(), weights)
    split_grads = torch.autograd.grad(split.square().sum(), weights)
    assert all(torch.equal(a, b) for a, b in zip(split_grads, reference_grads))


def test_sampler_computing_context_and_time_conditioning_once_equals_euler_steps_over_forward(expert):
    expert.eval()
    placeholders, proprio = torch.randn(BATCH, PLACEHOLDERS, CONTEXT_DIM), torch.randn(BATCH, PROPRIO_DIM)
    noise = torch.randn(BATCH, 20, 7)
    x = noise.clone()
    with torch.no_grad():
        for step in range(4):
            x = x + 0.25 * expert(x, torch.full((BATCH,), step * 0.25), placeholders, proprio)
    chunk = sample_actions(expert, placeholders, proprio, num_steps=4, noise=noise)
    with torch.no_grad():
        precomputed = euler_time_conditions(expert, 4, batch=BATCH)
    reused = [sample_actions(expert, placeholders, proprio, noise=noise, time_conditions=precomputed) for _ in range(2)]
    assert chunk.abs().sum() > 0
    assert all(torch.equal(c, x) for c in (chunk, *reused))


def test_guidance_one_is_the_unguided_sampler_and_zero_the_null_one(expert):
    expert.eval()
    placeholders, null = torch.randn(BATCH, PLACEHOLDERS, CONTEXT_DIM), torch.randn(BATCH, PLACEHOLDERS, CONTEXT_DIM)
    proprio, noise = torch.randn(BATCH, PROPRIO_DIM), torch.randn(BATCH, 20, 7)
    plain = sample_actions(expert, placeholders, proprio, noise=noise)
    assert torch.equal(sample_actions(expert, placeholders, proprio, noise=noise, null_placeholders=null,
                                      guidance=1.0), plain)
    unconditional = sample_actions(expert, null, proprio, noise=noise)
    torch.testing.assert_close(sample_actions(expert, placeholders, proprio, noise=noise, null_placeholders=null,
                                              guidance=0.0), unconditional, atol=1e-6, rtol=0)
    with pytest.raises(ValueError, match="null condition's placeholders"):
        sample_actions(expert, placeholders, proprio, noise=noise, guidance=2.0)


def test_guided_sampling_in_one_batch_equals_two_passes_per_euler_step(expert):
    expert.eval()
    placeholders, null = torch.randn(BATCH, PLACEHOLDERS, CONTEXT_DIM), torch.randn(BATCH, PLACEHOLDERS, CONTEXT_DIM)
    proprio, noise, w = torch.randn(BATCH, PROPRIO_DIM), torch.randn(BATCH, 20, 7), 2.5
    x = noise.clone()
    with torch.no_grad():
        for step in range(4):
            tau = torch.full((BATCH,), step * 0.25)
            conditional, unconditional = expert(x, tau, placeholders, proprio), expert(x, tau, null, proprio)
            x = x + 0.25 * (unconditional + w * (conditional - unconditional))
    guided = sample_actions(expert, placeholders, proprio, noise=noise, null_placeholders=null, guidance=w)
    torch.testing.assert_close(guided, x, atol=1e-5, rtol=0)
    assert not torch.allclose(guided, sample_actions(expert, placeholders, proprio, noise=noise), atol=1e-3)
