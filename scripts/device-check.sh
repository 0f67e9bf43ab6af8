#!/usr/bin/env bash
# The checks of a GPU machine as one command that writes JSON (docs/scale-out.md): the paper preset's
# bf16 update at batch 2 and 8 with peak memory, the tiny default's updates/s on one CPU thread and
# on CUDA, and batch-1 act latency of both presets (benchmarks/bench_device.py). Needs torch,
# transformers, peft, safetensors and numpy; pydantic & co. come from .device-wheels/
# (scripts/device-wheels.sh) when the machine lacks them, into a folder of their own, so nothing of
# the machine's Python changes. About 10 minutes at most: BUDGET_S (default 540) bounds the parts.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
OUT=${1:-benchmarks/results/device.json}
SITE=.device-site
if ! "$PY" -c "import pydantic" 2>/dev/null; then
    "$PY" -m pip install -q --no-index --find-links .device-wheels --target "$SITE" \
        pydantic pydantic-core annotated-types typing-inspection typing-extensions
fi
export PYTHONPATH="$PWD:$PWD/$SITE${PYTHONPATH:+:$PYTHONPATH}"
export HF_HUB_OFFLINE=1
exec timeout $(( ${BUDGET_S:-540} + 60 )) "$PY" benchmarks/bench_device.py --out "$OUT" --budget-s "${BUDGET_S:-540}" "${@:2}"
