import dataclasses

import pytest

from pave_core.sim.families import make_env, make_expert
from pave_core.sim.tasks import TASKS, TaskSpec, UnknownTaskError, get_task

pytestmark = pytest.mark.sim


def test_registry_contents():
    assert {"Lift", "Stack", "PickPlaceCan"} <= set(TASKS)
    for name, spec in TASKS.items():
        assert isinstance(spec, TaskSpec)
        assert spec.name == name
        assert spec.instruction and spec.instruction == spec.instruction.strip()
        assert isinstance(spec.horizon, int) and spec.horizon > 0
    assert TASKS["PickPlaceCan"].env_name == "PickPlaceCan"
    assert get_task("Lift") is TASKS["Lift"]


def test_taskspec_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        TASKS["Lift"].horizon = 1  # type: ignore[misc]


@pytest.mark.parametrize("factory", [get_task, make_env, make_expert])
def test_unknown_task(factory):
    with pytest.raises(UnknownTaskError) as info:
        factory("Liftt")
    assert isinstance(info.value, ValueError)
    msg = str(info.value)
    assert "'Liftt'" in msg
    for name, spec in TASKS.items():
        if spec.family == "libero":  # a suite's tasks as a range: libero_object.0 .. libero_object.9
            assert f"{spec.suite}.0 .. {spec.suite}." in msg
        else:
            assert name in msg
