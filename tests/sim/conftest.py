"""Fixtures for the simulator tests (robosuite + MuJoCo with EGL rendering)."""

import os

# Must happen before mujoco is first imported in this process.
os.environ.setdefault("MUJOCO_GL", "egl")

import importlib.util  # noqa: E402

import pytest  # noqa: E402

if importlib.util.find_spec("robosuite") is None or importlib.util.find_spec("mujoco") is None:
    collect_ignore_glob = ["test_*.py"]  # no simulator installed: nothing to run here


@pytest.fixture(scope="session")
def lift_env():
    from pave_core.sim.families import make_env

    with make_env("Lift") as env:
        yield env


@pytest.fixture(scope="session")
def stack_env():
    from pave_core.sim.families import make_env

    with make_env("Stack") as env:
        yield env
