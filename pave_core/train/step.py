"""One optimizer update of the actor (eq. 12), on any device, precision and data-parallel world.

Kept apart from the training loop (pave_core/train/actor.py, which reads Parquet features) so that
it imports torch and the model code only: scripts/device-check.sh times it on a GPU machine that has
neither the simulator, DVC nor pyarrow.
"""

from __future__ import annotations

import torch
from torch import nn

from pave_core.distributed import World, data_parallel
from pave_core.models.actor import ActorBatch, WorldActionActor
from pave_core.runtime import Runtime


class _ActorLoss(nn.Module):
    """eq. 12 as a module's forward, where DDP hooks its gradient all-reduce in."""

    def __init__(self, actor: WorldActionActor) -> None:
        super().__init__()
        self.actor = actor

    def forward(self, batch: ActorBatch) -> dict[str, torch.Tensor]:
        return self.actor.forward_train(batch)


def actor_loss_module(actor: WorldActionActor, world: World, runtime: Runtime) -> nn.Module:
    """What ``actor_update`` calls: the actor's loss, under DDP in a data-parallel world."""
    return data_parallel(_ActorLoss(actor), world, runtime.device)


def rank_batch(batch: ActorBatch, world: World, device: torch.device) -> ActorBatch:
    """The rows of a global batch that ``world``'s rank computes, on ``device``; a shard carries
    the global batch's mask sums, so its losses add up over the ranks to the global batch's."""
    if world.size > 1:
        totals = {f"{name}_total": batch[f"{name}_mask"].sum() for name in ("action", "local", "mh")
                  if f"{name}_mask" in batch}
        rows = world.shard(len(batch["actions"]))
        batch = {**{key: value[rows] for key, value in batch.items()}, **totals}
    return {key: value.to(device) for key, value in batch.items()}


def actor_update(loss_of: nn.Module, batch: ActorBatch, optimizer: torch.optim.Optimizer,
                 parameters: list[nn.Parameter], runtime: Runtime, world: World) -> dict[str, torch.Tensor]:
    """One update on the global ``batch`` (CPU tensors); returns this rank's loss terms. Flow noise
    and time are drawn here from torch's CPU RNG for the whole global batch, whatever the device
    and the rank, so every rank and device sees the noise one CPU process would."""
    batch["noise"] = torch.randn(batch["actions"].shape)
    batch["tau"] = torch.rand(len(batch["actions"]))
    with runtime.autocast():
        losses = loss_of(rank_batch(batch, world, runtime.device))
    optimizer.zero_grad(set_to_none=True)
    # DDP averages the ranks' gradients; each rank's loss is its share of the global sum
    (losses["loss"] * world.size).backward()
    torch.nn.utils.clip_grad_norm_(parameters, 1.0)
    optimizer.step()
    return losses
