"""Simulation: task registry (``tasks``), deterministic robosuite environments (``env``), a fast
camera renderer (``render``) and scripted experts (``experts``).

Nothing is re-exported here, so importing the light task registry does not import the simulator
modules (and a DVC stage that only needs task names does not depend on them). robosuite and
mujoco themselves are imported on the first ``make_env`` call.
"""
