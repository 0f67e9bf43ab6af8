"""Action and proprioception normalisation, fitted at training time and shipped with the actor."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

NORMALIZER_FILE = "normalizer.json"
_STD_FLOOR = 1e-3  # a constant dimension (e.g. an unused rotation) must not blow up


@dataclass
class Normalizer:
    """Per-dimension z-scores of actions and proprioception, fitted on the training anchors."""

    action_mean: np.ndarray
    action_std: np.ndarray
    proprio_mean: np.ndarray
    proprio_std: np.ndarray

    @classmethod
    def fit(cls, actions: np.ndarray, proprio: np.ndarray) -> "Normalizer":
        return cls(actions.mean(0), np.maximum(actions.std(0), _STD_FLOOR),
                   proprio.mean(0), np.maximum(proprio.std(0), _STD_FLOOR))

    def save(self, path: Path) -> None:
        path.write_text(json.dumps({k: np.asarray(v, np.float64).round(8).tolist()
                                    for k, v in self.__dict__.items()}, indent=2) + "\n")

    @classmethod
    def load(cls, path: Path) -> "Normalizer":
        return cls(**{k: np.asarray(v, np.float32) for k, v in json.loads(path.read_text()).items()})
