"""Which seed draws which random init: frozen parts from model.init_seed, trainable parts from
actor.seed, each part from its own stream, so that changing one seed never redraws the other
seed's parts and the order in which modules are built does not matter."""

from __future__ import annotations

import contextlib
import hashlib
from typing import Iterator, NamedTuple

import torch


class ActorSeeds(NamedTuple):
    frozen: int  # model.init_seed: encoder (random init), projector, Qwen base and token embeddings
    trainable: int  # actor.seed: LoRA, placeholders, action expert, predictors


@contextlib.contextmanager
def seeded(seed: int | None, part: str) -> Iterator[None]:
    """Inside, torch's global RNG draws ``part``'s stream of ``seed``; outside it is as before.
    ``seed`` None leaves the global RNG as it is (the caller seeded it)."""
    if seed is None:
        yield
        return
    stream = int.from_bytes(hashlib.sha256(f"{seed}:{part}".encode()).digest()[:8], "little")
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(stream)
        yield
