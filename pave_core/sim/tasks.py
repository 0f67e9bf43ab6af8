"""Registry of the simulated manipulation tasks (Panda arm): two families.

* ``robosuite``: Lift, Stack, PickPlaceCan (robosuite's own environments).
* ``libero``: LIBERO's suites libero_spatial, libero_object, libero_goal, libero_10 and libero_90,
  task ``i`` of suite ``s`` named ``s.i`` (``libero_object.0`` .. ``libero_object.9``). The name
  is a file-name component (episode ids, MCAP and GIF names) and a Hydra/YAML key, so it has no
  ``/``; in a Hydra override give per-task keys as a dict (``++sim.horizon={libero_object.0:300}``),
  since a dotted key path would split at the ``.``.
* LIBERO-PRO's perturbed variants of four of those suites, as suites of their own named
  ``<suite>_<perturbation>`` (LIBERO-PRO's names): ``libero_object_swap.0`` is ``libero_object.0``
  with its objects' initial positions swapped (``swap``), ``_lan`` its instruction paraphrased, ``_task``
  a different task in the same scene. Evaluation tasks: their ``original`` names the task they perturb.

This module is import-light on purpose: it does not import robosuite, mujoco or libero, so task
names and horizons can be listed without building a simulator. LIBERO's task list and instructions
come from :mod:`pave_core.sim.libero_table`, a static table generated from LIBERO's benchmark
registry by ``scripts/libero_table.py`` (and checked against it by ``tests/sim/test_libero.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

from pave_core.sim.libero_table import LIBERO_PRO_TASKS, LIBERO_TASKS

__all__ = [
    "FAMILIES",
    "LIBERO_FIXED_STATES",
    "LIBERO_HORIZONS",
    "LIBERO_PRO_DIMENSIONS",
    "LIBERO_PRO_SUITES",
    "STRATEGIES",
    "Strategy",
    "TaskSpec",
    "TASKS",
    "UnknownTaskError",
    "get_task",
    "libero_task_name",
    "liberopro_variant",
    "task_names",
]

#: Fixed init states per LIBERO task (its ``heldout`` split; LIBERO's evaluation protocol: 50 trials).
LIBERO_FIXED_STATES = 50

#: Task families: which code builds a task's environment (pave_core.sim.env / pave_core.sim.libero).
FAMILIES = ("robosuite", "libero")

#: Step limit per LIBERO suite (openpi's LIBERO protocol: max_steps; the 10 settle steps after each
#: reset are not counted). libero_90 has no openpi limit; 400 like LIBERO's longest 10-suite tasks.
LIBERO_HORIZONS = {
    "libero_spatial": 220,
    "libero_object": 280,
    "libero_goal": 300,
    "libero_10": 520,
    "libero_90": 400,
}


#: LIBERO-PRO's variant suites PAVE registers: ``{variant suite: (LIBERO suite, perturbation)}``, the
#: files from ``rpent-liberopro``. swap: objects' initial positions exchanged; lan: the instruction
#: paraphrased; task: another task in the same scene. Its fourth perturbation, ``object`` (objects
#: replaced by recoloured/resized ones), needs object classes that rpent-libero lacks (docs/libero.md).
LIBERO_PRO_SUITES = {
    f"{suite}_{perturbation}": (suite, perturbation)
    for suite in ("libero_spatial", "libero_object", "libero_goal", "libero_10")
    for perturbation in ("swap", "lan", "task")
}
#: The robustness dimensions that evaluate a LIBERO task's variant (pave_core/sim/perturbations.py), here
#: so the config can check them without importing the simulator: ``{dimension: perturbation}``.
LIBERO_PRO_DIMENSIONS = {f"liberopro_{perturbation}": perturbation for perturbation in ("swap", "lan", "task")}


class UnknownTaskError(ValueError):
    """Raised for a task name that is not in :data:`TASKS`."""


@dataclass(frozen=True)
class TaskSpec:
    """One simulated task.

    Attributes:
        name: registry key (the name used everywhere in PAVE).
        env_name: robosuite environment name passed to ``robosuite.make``.
        instruction: natural-language instruction given to the policy.
        horizon: maximum episode length in control steps (20 Hz), i.e. M_task. robosuite
            tasks: about 2.5x the scripted expert's mean episode length (see
            ``benchmarks/results/collect.json``); LIBERO tasks: the suite's step limit
            (:data:`LIBERO_HORIZONS`).
        family: which family builds the environment (:data:`FAMILIES`).
        suite: LIBERO suite (``libero_object`` ...); None for robosuite tasks.
        index: the task's index in its LIBERO suite (task order 0); None for robosuite tasks.
        original: for a LIBERO-PRO variant, the registry name of the task it perturbs (same index in
            the unperturbed suite); None otherwise.
        paraphrases: rewordings of the instruction that keep its meaning, for the robustness
            suite's ``language`` dimension; () where none are written (LIBERO's tasks: LIBERO-PRO's
            ``lan`` variants paraphrase those, :func:`paraphrases_of`).

    For a LIBERO task ``env_name`` is LIBERO's task name (its bddl file's stem; a LIBERO-PRO variant's
    file has its original's stem).
    """

    name: str
    env_name: str
    instruction: str
    horizon: int
    family: str = "robosuite"
    suite: str | None = None
    index: int | None = None
    original: str | None = None
    paraphrases: tuple[str, ...] = ()


#: LIBERO suites with a scripted expert (pave_core/sim/libero_experts.py), so with demonstrations.
SCRIPTED_LIBERO_SUITES = ("libero_spatial", "libero_object")

#: The strategies a robosuite task's scripted expert can follow (pave_core/sim/experts.py: direct,
#: detour, hasty); LIBERO's experts are direct only. Here, not there, so params can be checked
#: without importing the experts.
Strategy = Literal["direct", "detour", "hasty"]
STRATEGIES: tuple[Strategy, ...] = get_args(Strategy)


def libero_task_name(suite: str, index: int) -> str:
    """Registry name of task ``index`` of LIBERO suite ``suite``: ``f"{suite}.{index}"``."""
    return f"{suite}.{int(index)}"


TASKS: dict[str, TaskSpec] = {
    spec.name: spec
    for spec in (
        # Scripted-expert episode lengths (pave_core.sim.experts, init states 0-49, all
        # successful): Lift mean 35 (max 39), Stack 73 (max 84), PickPlaceCan 161 (max 213)
        # steps; horizons are ~2.5x the mean. Measured by benchmarks/bench_collect.py.
        TaskSpec("Lift", "Lift", "lift the red cube", horizon=90, paraphrases=(
            "pick up the red cube", "raise the red block off the table", "grab the red cube and lift it")),
        TaskSpec("Stack", "Stack", "stack the red cube on top of the green cube", horizon=180, paraphrases=(
            "put the red cube on the green cube", "place the red block on top of the green block",
            "pick up the red cube and set it on the green one")),
        TaskSpec(
            "PickPlaceCan",
            "PickPlaceCan",
            # bin2 (world +y) is the right-hand bin in agentview; the can's compartment is
            # its +x (front, toward the camera) +y (right) quarter.
            "pick up the can and put it in the front right compartment of the right bin",
            horizon=400,
            paraphrases=("put the can in its bin", "move the coke can into the matching bin",
                         "pick up the can and drop it in the right bin"),
        ),
    )
}
TASKS.update(
    (spec.name, spec)
    for spec in (
        TaskSpec(
            libero_task_name(suite, i), env_name, instruction, horizon=LIBERO_HORIZONS[suite],
            family="libero", suite=suite, index=i,
        )
        for suite, tasks in LIBERO_TASKS.items()
        for i, (env_name, instruction) in enumerate(tasks)
    )
)
TASKS.update(
    (spec.name, spec)
    for spec in (
        TaskSpec(
            libero_task_name(variant, i), env_name, instruction, horizon=LIBERO_HORIZONS[suite],
            family="libero", suite=variant, index=i, original=libero_task_name(suite, i),
        )
        for variant, (suite, _) in LIBERO_PRO_SUITES.items()
        for i, env_name, instruction in LIBERO_PRO_TASKS[variant]
    )
)


def _valid_names() -> str:
    """Every registered name, LIBERO suites as ranges (``libero_object.0`` .. ``libero_object.9``; a
    LIBERO-PRO suite's missing variants named)."""
    parts = [name for name, spec in TASKS.items() if spec.family != "libero"]
    parts += [f"{suite}.0 .. {suite}.{len(tasks) - 1}" for suite, tasks in LIBERO_TASKS.items()]
    for variant, (suite, _) in LIBERO_PRO_SUITES.items():
        present = {row[0] for row in LIBERO_PRO_TASKS[variant]}
        absent = [str(i) for i in range(len(LIBERO_TASKS[suite])) if i not in present]
        parts.append(f"{variant}.0 .. {variant}.{len(LIBERO_TASKS[suite]) - 1}"
                     + (f" (not {', '.join(absent)})" if absent else ""))
    return ", ".join(parts)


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
            f"unknown task {name!r}; valid tasks: {_valid_names()}"
        ) from None


def paraphrases_of(task: str) -> tuple[str, ...]:
    """The rewordings the robustness suite's ``language`` dimension draws from: the task's own, else
    (a LIBERO task) the instruction of its LIBERO-PRO ``lan`` variant; () where there is neither."""
    spec = get_task(task)
    if spec.paraphrases or spec.family != "libero":
        return spec.paraphrases
    try:
        return (get_task(liberopro_variant(task, "lan")).instruction,)
    except ValueError:
        return ()


def liberopro_variant(task: str, perturbation: str) -> str:
    """Registry name of LIBERO-PRO's ``perturbation`` variant of ``task`` (``libero_object.0``, ``"swap"``
    -> ``libero_object_swap.0``): what a ``liberopro_*`` robustness dimension evaluates in its place.

    Raises:
        UnknownTaskError: ``task`` is not registered.
        ValueError: ``task`` has no such variant (not a task of LIBERO-PRO's four suites, or a variant
            left out for its malformed bddl file).
    """
    spec = get_task(task)
    name = libero_task_name(f"{spec.suite}_{perturbation}", spec.index) if spec.family == "libero" else None
    if name not in TASKS or TASKS[name].original != task:
        suites = sorted({s for s, _ in LIBERO_PRO_SUITES.values()})
        raise ValueError(f"task {task!r} has no LIBERO-PRO {perturbation!r} variant (LIBERO-PRO perturbs the "
                         f"tasks of {', '.join(suites)}; the registered variants: {_valid_names()})")
    return name
