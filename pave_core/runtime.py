"""Where the model code runs: params.runtime's device and precision, resolved in each process.

``auto`` picks CUDA when torch sees a GPU. Every random draw stays on CPU generators whatever the
device (batch indices, label dropout, flow noise), so a CUDA run samples the batches and noise of a
CPU run with the same seed and only the arithmetic differs. fp32 on the CPU runs exactly the code
path (and gives exactly the bytes) of the project before devices existed. Imports torch only: the
model code must run where neither the simulator nor DVC is installed (scripts/device-check.sh).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import ContextManager

import torch


class DeviceError(ValueError):
    """A device that this machine does not have (the message names the param)."""


def device_type(name: str) -> str:
    """What a runtime.device setting means here: "cpu" or "cuda" (auto resolved, index dropped).
    The config hash covers this: which card of a kind runs a stage does not change its bytes."""
    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    return name.split(":")[0]


def resolve_device(name: str, local_rank: int = 0) -> torch.device:
    """The torch device of a runtime.device setting; ``cuda`` means the local rank's card."""
    kind = device_type(name)
    if kind == "cpu":
        return torch.device("cpu")
    if not torch.cuda.is_available():
        raise DeviceError(f"runtime.device={name}: torch {torch.__version__} sees no CUDA device on this "
                          "machine; use auto or cpu")
    index = int(name.split(":")[1]) if ":" in name else local_rank
    if index >= torch.cuda.device_count():
        raise DeviceError(f"runtime.device={name}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    return torch.device("cuda", index)


@dataclass(frozen=True)
class Runtime:
    device: torch.device
    precision: str = "fp32"  # fp32 | bf16

    @classmethod
    def of(cls, device: str = "cpu", precision: str = "fp32", local_rank: int = 0) -> "Runtime":
        return cls(resolve_device(device, local_rank), precision)

    def autocast(self) -> ContextManager:
        """bf16: autocast of the forward pass (matmuls in bfloat16, reductions and losses in fp32)."""
        if self.precision == "fp32":
            return contextlib.nullcontext()
        return torch.autocast(self.device.type, dtype=torch.bfloat16)

    def lineage(self) -> dict[str, str]:
        """What ARTIFACT.json records of the device an artifact was computed on."""
        name = torch.cuda.get_device_name(self.device) if self.device.type == "cuda" else "cpu"
        return {"device": str(self.device), "device_name": name, "precision": self.precision}


CPU = Runtime(torch.device("cpu"))
