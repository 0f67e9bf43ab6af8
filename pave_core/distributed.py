"""Data-parallel training (DDP over torch.distributed), launched by torchrun or its launcher.

Every rank draws the whole global batch from the same seeded generators (indices, label dropout,
flow noise) and computes its contiguous share of the rows. Losses are normalised by sums over the
global batch, so the all-reduced gradient is the gradient one process computes on that batch and
the schedule is the one-process schedule; gradients are averaged by DDP (NCCL on GPUs, gloo on the
CPU), so every rank holds the same weights. Rank 0 alone writes the artifact.

``launch`` runs N ranks on this machine through torchrun's own launcher (the elastic agent
``torchrun --standalone`` uses); a stage started by a user's torchrun (several machines) finds its
rank in the environment torchrun sets and joins that world instead.
"""

from __future__ import annotations

import contextlib
import logging
import os
import uuid
from dataclasses import dataclass
from typing import Callable, ContextManager, Iterator, Sequence

import torch
import torch.distributed as dist
from torch import nn


class RankFailedError(RuntimeError):
    """A rank of a data-parallel run died or failed (the message names it)."""


@dataclass(frozen=True)
class World:
    rank: int = 0
    size: int = 1
    local_rank: int = 0

    @property
    def writes(self) -> bool:
        return self.rank == 0

    def shard(self, rows: int) -> slice:
        """This rank's contiguous share of a global batch of ``rows`` (a multiple of the size)."""
        if rows % self.size:
            raise ValueError(f"a batch of {rows} does not split over {self.size} processes")
        share = rows // self.size
        return slice(self.rank * share, (self.rank + 1) * share)


SINGLE = World()


def current_world() -> World:
    """The world torchrun started this process in (its RANK, WORLD_SIZE, LOCAL_RANK), else one process."""
    if "WORLD_SIZE" not in os.environ:
        return SINGLE
    return World(int(os.environ["RANK"]), int(os.environ["WORLD_SIZE"]), int(os.environ.get("LOCAL_RANK", 0)))


def check_size(world: World, processes: int, key: str) -> None:
    if world.size != processes:
        raise RankFailedError(f"{key}={processes} but torchrun started {world.size} processes: set it to "
                              "torchrun's world size")


@contextlib.contextmanager
def process_group(world: World, device: torch.device) -> Iterator[None]:
    """The default process group for the duration (nothing for one process)."""
    if world.size == 1:
        yield
        return
    if device.type == "cuda":
        torch.cuda.set_device(device)
    dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    try:
        yield
    finally:
        dist.destroy_process_group()


def data_parallel(module: nn.Module, world: World, device: torch.device) -> nn.Module:
    """``module`` with DDP's gradient all-reduce; itself for one process."""
    if world.size == 1:
        return module
    return nn.parallel.DistributedDataParallel(module, device_ids=[device.index] if device.type == "cuda" else None)


def sum_over_ranks(values: dict[str, torch.Tensor], world: World) -> dict[str, torch.Tensor]:
    """Each value summed over the ranks (detached); the values themselves for one process."""
    if world.size == 1:
        return values
    names = sorted(values)
    stacked = torch.stack([values[n].detach().float() for n in names])
    dist.all_reduce(stacked)
    return dict(zip(names, stacked.unbind()))


def rank_zero(writer: ContextManager, world: World) -> ContextManager:
    """``writer`` (an ArtifactWriter) on rank 0; on the other ranks a context giving None."""
    return writer if world.writes else contextlib.nullcontext(None)


def _describe(failure) -> str:
    if failure.exitcode is not None and failure.exitcode < 0:
        return f"killed by {failure.signal_name()}"
    message = failure.message if isinstance(failure.message, str) else ""
    return f"exit code {failure.exitcode}" + (f": {message.splitlines()[-1]}" if message.strip() else "")


def launch(processes: int, entrypoint: Callable, args: Sequence) -> None:
    """``entrypoint(*args)`` in ``processes`` ranks on this machine (torchrun --standalone's agent);
    one that dies or raises ends them all and raises RankFailedError naming it."""
    from torch.distributed.elastic.multiprocessing.errors import ChildFailedError
    from torch.distributed.launcher.api import LaunchConfig, elastic_launch

    config = LaunchConfig(min_nodes=1, max_nodes=1, nproc_per_node=processes, run_id=uuid.uuid4().hex,
                          rdzv_backend="c10d", rdzv_endpoint="localhost:0", max_restarts=0,
                          monitor_interval=0.2, start_method="spawn")
    # the agent logs each rank's death at length; the stage reports the first failure in one line
    agent_log = logging.getLogger("torch.distributed.elastic")
    level = agent_log.level
    agent_log.setLevel(logging.CRITICAL)
    try:
        elastic_launch(config, entrypoint)(*args)
    except ChildFailedError as err:
        rank, failure = err.get_first_failure()
        raise RankFailedError(f"rank {rank} of {processes} failed ({_describe(failure)})") from None
    finally:
        agent_log.setLevel(level)
