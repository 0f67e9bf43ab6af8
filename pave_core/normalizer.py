"""Action and proprioception normalisation, fitted at training time and shipped with the actor."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pave_core.config import ActionScaling

NORMALIZER_FILE = "normalizer.json"
_STD_FLOOR = 1e-3  # a constant dimension (e.g. an unused rotation) must not blow up


@dataclass
class Normalizer:
    """Per-dimension ``(x - mean) / std`` of actions and proprioception, fitted on the training
    anchors. Proprioception always takes z-scores; actions take z-scores, or with ``range`` the
    centre and half-width of each dimension's [min, max] (so they land in [-1, 1], the scaling of
    diffusion_policy), which ``mean``/``std`` then hold, so deployment inverts both alike."""

    action_mean: np.ndarray
    action_std: np.ndarray
    proprio_mean: np.ndarray
    proprio_std: np.ndarray

    @classmethod
    def fit(cls, actions: np.ndarray, proprio: np.ndarray, action_scaling: ActionScaling = "zscore") -> "Normalizer":
        if action_scaling == "range":
            low, high = actions.min(0), actions.max(0)
            action_centre, action_scale = (high + low) / 2, (high - low) / 2
        elif action_scaling == "zscore":
            action_centre, action_scale = actions.mean(0), actions.std(0)
        else:
            raise ValueError(f"unknown action_scaling {action_scaling!r} (known: zscore, range)")
        return cls(action_centre, np.maximum(action_scale, _STD_FLOOR),
                   proprio.mean(0), np.maximum(proprio.std(0), _STD_FLOOR))

    def save(self, path: Path) -> None:
        path.write_text(json.dumps({k: np.asarray(v, np.float64).round(8).tolist()
                                    for k, v in self.__dict__.items()}, indent=2) + "\n")

    @classmethod
    def load(cls, path: Path) -> "Normalizer":
        return cls(**{k: np.asarray(v, np.float32) for k, v in json.loads(path.read_text()).items()})
