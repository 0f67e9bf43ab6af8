#!/usr/bin/env bash
# Wheels of what the model code needs beyond the GPU image (Python 3.12, torch, transformers, peft,
# safetensors, numpy; no pydantic), for scripts/device-check.sh on a machine that reaches no package
# index: run here, then carry .device-wheels/ with the working tree. The versions are this venv's.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
OUT=${1:-.device-wheels}
PYTHON_VERSION=${DEVICE_PYTHON_VERSION:-3.12}
packages=$("$PY" - <<'PY'
from importlib.metadata import version
print(" ".join(f"{name}=={version(name)}" for name in
               ("pydantic", "pydantic-core", "annotated-types", "typing-inspection", "typing-extensions")))
PY
)
mkdir -p "$OUT"
# shellcheck disable=SC2086  # one word per requirement
"$PY" -m pip download -q --no-deps --only-binary=:all: --python-version "$PYTHON_VERSION" \
    --platform manylinux2014_x86_64 --platform manylinux_2_17_x86_64 -d "$OUT" $packages
du -sh "$OUT"
