"""scripts/device-check.sh's benchmark runs where only torch and the model's libraries are: here
with the simulator, DVC, MCAP, Polars and pyarrow made unimportable, on its CPU path."""

import json
import os
import subprocess
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
ABSENT = ("mujoco", "robosuite", "dvc", "polars", "mcap", "mcap_protobuf", "pyarrow", "ray")
WITHOUT = f"""
import runpy, sys
class Absent:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {ABSENT!r}:
            raise ImportError(f"{{name}} is not on the GPU image")
sys.meta_path.insert(0, Absent())
import pave_core.models, pave_core.policy, pave_core.train.step, pave_core.runtime, pave_core.distributed
sys.argv = ["bench_device.py", *sys.argv[1:]]
runpy.run_path("benchmarks/bench_device.py", run_name="__main__")
"""


def test_the_device_benchmark_imports_without_the_simulator_dvc_or_mcap_and_writes_its_json(tmp_path):
    out = tmp_path / "device.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-c", WITHOUT, "--quick", "--budget-s", "120", "--out", str(out)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(out.read_text())
    assert report["tiny_actor_updates"]["cpu_1_thread"]["updates"] == 3
    assert report["act_latency"]["tiny_cpu_fp32"]["chunk"] == [20, 7]
    assert report["paper_preset_vjepa2_1"]["encoder_parameters"] == 304_680_960
    if not torch.cuda.is_available():
        assert report["paper_preset_train"].startswith("skipped: no CUDA device")
        assert report["tiny_actor_updates"]["cuda"].startswith("skipped: no CUDA device")
