"""The flow loss must go down when the actor fits one fixed small batch."""

import torch


def _fm(actor, batch) -> float:
    """L_FM averaged over 8 fixed draws of (noise, tau): one draw is too noisy to compare."""
    values = []
    for seed in range(8):
        torch.manual_seed(100 + seed)
        with torch.no_grad():
            values.append(actor.forward_train(batch)["fm"].item())
    return sum(values) / len(values)


def test_flow_loss_decreases_on_fixed_batch(actor, make_batch):
    batch = make_batch(batch_size=8)
    before = _fm(actor, batch)
    optimiser = torch.optim.Adam(actor.trainable_parameters(), lr=2e-3)
    torch.manual_seed(0)
    for _ in range(30):
        optimiser.zero_grad()
        actor.forward_train(batch)["loss"].backward()
        optimiser.step()
    assert _fm(actor, batch) < 0.9 * before


def test_only_lora_placeholders_expert_and_predictors_train(actor):
    trainable = {n for n, p in actor.named_parameters() if p.requires_grad}
    assert trainable
    for name in trainable:
        assert (
            "lora_" in name
            or name == "backbone.placeholders"
            or name.startswith(("action_expert.", "local_predictor.", "mh_predictor."))
        ), name
