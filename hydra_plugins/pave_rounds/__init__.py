"""Hydra resolver ``${pave_rounds:N}`` for DVC's Hydra composition (``dvc exp run -S rounds=N``).

DVC templating has no arithmetic, so round r cannot name round r-1 by itself; the resolver expands
``rounds`` into ``{"1": {"prev": "0"}, ...}`` for dvc.yaml's ``foreach``. Hydra imports every module
under ``hydra_plugins`` when it scans for plugins, which is what registers it.
"""

from pave_core.config import register_round_resolver

register_round_resolver()
