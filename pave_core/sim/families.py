"""A task's simulator and scripted expert, built by its family: the one module that knows every
family. robosuite's tasks are built by :mod:`pave_core.sim.env` and :mod:`pave_core.sim.experts`,
LIBERO's by :mod:`pave_core.sim.libero` and :mod:`pave_core.sim.libero_experts`; each family imports
the shared base and nothing imports back (tests/test_imports.py). LIBERO's modules are imported on
the first LIBERO task, so a robosuite-only run never loads them."""

from __future__ import annotations

from pave_core.sim.env import SimEnv
from pave_core.sim.experts import Expert, make_robosuite_expert
from pave_core.sim.tasks import Strategy, get_task

__all__ = ["make_env", "make_expert"]


def make_env(task: str, image_size: int = 64, *, render: bool = True) -> SimEnv:
    """The :class:`SimEnv` of registered task ``task``: a robosuite task, or a LIBERO one
    (:class:`pave_core.sim.libero.LiberoEnv`).

    ``render=False`` skips the cameras (images are all-zero arrays of the usual shape); it is ~4x
    faster and meant for evaluating scripted experts, not for recording data.

    Raises:
        UnknownTaskError: for an unregistered task name.
    """
    spec = get_task(task)
    if spec.family == "libero":
        from pave_core.sim.libero import LiberoEnv

        return LiberoEnv(spec, image_size=image_size, render=render)
    return SimEnv(spec, image_size=image_size, render=render)


def make_expert(task: str, strategy: Strategy = "direct") -> Expert:
    """The scripted expert of registered task ``task`` following ``strategy``
    (:data:`pave_core.sim.tasks.STRATEGIES`; LIBERO's experts know ``direct`` only).

    Raises:
        UnknownTaskError: for an unregistered task name.
        NotImplementedError: for a registered task without an expert, or without that strategy.
    """
    spec = get_task(task)
    if spec.family == "libero":
        if strategy != "direct":
            raise NotImplementedError(f"no {strategy!r} strategy for LIBERO task {task!r}: its expert is direct only")
        from pave_core.sim.libero_experts import make_libero_expert

        return make_libero_expert(spec)
    return make_robosuite_expert(spec, strategy)
