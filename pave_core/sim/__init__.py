"""Simulation: task registry (``tasks``), deterministic robosuite environments (``env``), a fast
camera renderer (``render``), scripted experts and their strategies (``experts``), LIBERO's family
(``libero``, ``libero_experts``), what builds either by a task's family (``families``) and the
classifier that names the strategy a trajectory followed (``behaviour``).

Nothing is re-exported here, so importing the light task registry does not import the simulator
modules (and a DVC stage that only needs task names does not depend on them). robosuite and
mujoco themselves are imported on the first ``families.make_env`` call.
"""
