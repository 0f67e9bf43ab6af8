"""Registry of the simulated manipulation tasks (robosuite, Panda arm).

This module is import-light on purpose: it does not import robosuite or mujoco, so task
names and horizons can be listed without building a simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["TaskSpec", "TASKS", "UnknownTaskError", "get_task", "task_names"]


class UnknownTaskError(ValueError):
    """Raised for a task name that is not in :data:`TASKS`."""


@dataclass(frozen=True)
class TaskSpec:
    """One simulated task.

    Attributes:
        name: registry key (the name used everywhere in PAVE).
        env_name: robosuite environment name passed to ``robosuite.make``.
        instruction: natural-language instruction given to the policy.
        horizon: maximum episode length in control steps (20 Hz), i.e. M_task. Chosen
            about 2.5x the scripted expert's mean episode length (see
            ``benchmarks/results/collect.json``).
    """

    name: str
    env_name: str
    instruction: str
    horizon: int


TASKS: dict[str, TaskSpec] = {
    spec.name: spec
    for spec in (
        # Scripted-expert episode lengths (pave_core.sim.experts, init states 0-49, all
        # successful): Lift mean 35 (max 39), Stack 73 (max 84), PickPlaceCan 161 (max 213)
        # steps; horizons are ~2.5x the mean. Measured by benchmarks/bench_collect.py.
        TaskSpec("Lift", "Lift", "lift the red cube", horizon=90),
        TaskSpec("Stack", "Stack", "stack the red cube on top of the green cube", horizon=180),
        TaskSpec(
            "PickPlaceCan",
            "PickPlaceCan",
            # bin2 (world +y) is the right-hand bin in agentview; the can's compartment is
            # its +x (front, toward the camera) +y (right) quarter.
            "pick up the can and put it in the front right compartment of the right bin",
            horizon=400,
        ),
    )
}


def task_names() -> list[str]:
    """Names of all registered tasks, in registry order."""
    return list(TASKS)


def get_task(name: str) -> TaskSpec:
    """Return the :class:`TaskSpec` registered as ``name``.

    Raises:
        UnknownTaskError: if ``name`` is not registered; the message lists valid names.
    """
    try:
        return TASKS[name]
    except (KeyError, TypeError):
        raise UnknownTaskError(
            f"unknown task {name!r}; valid tasks: {', '.join(TASKS)}"
        ) from None
