"""What a stage process imports before it does anything: the stages that run no model must not pay
for transformers and the model code (2.5-3.5 s of each one's start-up on a 2-core CPU)."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("module", ["stages.pool", "stages.advantages", "stages.relabel"])
def test_a_stage_that_runs_no_model_imports_no_model_library(module):
    script = f"import sys, {module}; print(*sorted({{'transformers', 'peft'}} & set(sys.modules)))"
    imported = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.split()
    assert imported == []
