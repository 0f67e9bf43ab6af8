"""Loss shapes, mask semantics and the eq. 12 wiring."""

import pytest
import torch

from pave_core.models import (
    ActorConfig,
    WorldActionActor,
    flow_interpolate,
    flow_matching_loss,
    masked_cosine_loss,
)
from pave_core.models.action_expert import chunk_flow_matching_loss


def test_flow_interpolate_endpoints_and_target():
    a, eps = torch.randn(3, 20, 7), torch.randn(3, 20, 7)
    x, u = flow_interpolate(a, eps, torch.tensor([0.0, 1.0, 0.25]))
    assert x.shape == u.shape == (3, 20, 7)
    torch.testing.assert_close(x[0], eps[0])  # tau=0 is noise
    torch.testing.assert_close(x[1], a[1])  # tau=1 is the chunk
    torch.testing.assert_close(x[2], 0.75 * eps[2] + 0.25 * a[2])
    torch.testing.assert_close(u, a - eps)


def test_flow_matching_loss_sums_dims_and_ignores_masked_steps():
    pred, target = torch.zeros(2, 20, 7), torch.ones(2, 20, 7)
    mask = torch.ones(2, 20)
    mask[1, 10:] = 0
    loss = flow_matching_loss(pred, target, mask)
    assert loss.shape == ()
    torch.testing.assert_close(loss, torch.tensor(7.0))  # ||1||^2 over 7 dims, per valid step
    perturbed = pred.clone()
    perturbed[1, 10:] = 100.0
    torch.testing.assert_close(flow_matching_loss(perturbed, target, mask), loss)
    assert flow_matching_loss(pred, target, torch.zeros(2, 20)) == 0



def test_chunk_flow_matching_loss_is_eq3_per_chunk():
    pred, target = torch.zeros(3, 20, 7), torch.ones(3, 20, 7)
    target[1] = 2.0  # ||2||^2 = 28 per step
    mask = torch.ones(3, 20)
    mask[1, 10:] = 0
    mask[2] = 0
    pred[1, 10:] = 100.0  # masked steps count for nothing
    torch.testing.assert_close(chunk_flow_matching_loss(pred, target, mask), torch.tensor([7.0, 28.0, 0.0]))
    # with equal valid steps per chunk, the batch's eq. 3 is the mean of the chunks'
    full = torch.ones(3, 20)
    torch.testing.assert_close(chunk_flow_matching_loss(pred, target, full).mean(),
                               flow_matching_loss(pred, target, full))

@pytest.mark.parametrize("mask_shape", [(3,), (3, 4)])
def test_masked_cosine_loss_ignores_masked_pairs(mask_shape):
    tokens = (*mask_shape, 10, 16)
    target = torch.randn(tokens)
    mask = torch.ones(mask_shape)
    mask[(1,) * len(mask_shape)] = 0
    loss = masked_cosine_loss(target, target, mask)
    assert loss.shape == ()
    assert loss.abs() < 1e-5  # identical tokens
    torch.testing.assert_close(masked_cosine_loss(-target, target, mask), torch.tensor(2.0))
    pred = target.clone()
    pred[(1,) * len(mask_shape)] = torch.randn(10, 16)  # only the masked pair changes
    torch.testing.assert_close(masked_cosine_loss(pred, target, mask), loss)


def test_forward_train_terms(actor, batch, config):
    out = actor.forward_train(batch)
    assert set(out) == {"loss", "fm", "local", "mh"}
    assert all(v.shape == () and torch.isfinite(v) for v in out.values())
    torch.testing.assert_close(
        out["loss"].detach(), out["fm"] + config.lambda_local * out["local"] + config.lambda_mh * out["mh"]
    )


def test_forward_train_ignores_masked_entries(actor, batch):
    torch.manual_seed(3)
    reference = actor.forward_train(batch)
    perturbed = dict(batch)
    perturbed["actions"] = batch["actions"].clone()
    perturbed["actions"][0, 15:] = float("nan")  # padded steps may hold anything, even NaN
    perturbed["local_targets"] = batch["local_targets"].clone()
    perturbed["local_targets"][1] += 5.0
    perturbed["mh_targets"] = batch["mh_targets"].clone()
    perturbed["mh_targets"][2, 1:] = torch.randn_like(perturbed["mh_targets"][2, 1:])
    torch.manual_seed(3)
    out = actor.forward_train(perturbed)
    for key in reference:
        torch.testing.assert_close(out[key], reference[key])


def test_predictor_weights_do_not_affect_flow_loss(actor, batch):
    torch.manual_seed(3)
    before = actor.forward_train(batch)
    with torch.no_grad():
        for p in [*actor.local_predictor.parameters(), *actor.mh_predictor.parameters()]:
            p.add_(1.0)
    torch.manual_seed(3)
    after = actor.forward_train(batch)
    torch.testing.assert_close(after["fm"], before["fm"])
    assert not torch.allclose(after["mh"], before["mh"])


def test_zero_weights_skip_branches(config, batch):
    config = ActorConfig.model_validate({**config.model_dump(), "lambda_local": 0.0, "lambda_mh": 0.0})
    actor = WorldActionActor(config)
    assert actor.local_predictor is None and actor.mh_predictor is None
    fm_only = {k: v for k, v in batch.items() if not k.startswith(("local_", "mh_"))}
    out = actor.forward_train(fm_only)
    assert out["local"] == 0 and out["mh"] == 0
    torch.testing.assert_close(out["loss"].detach(), out["fm"])
