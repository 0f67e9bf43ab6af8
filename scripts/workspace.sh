#!/usr/bin/env bash
# Usage: scripts/workspace.sh PROFILE DIR [HYDRA OVERRIDES...]
# Run the real dvc.yaml on a profile (conf/profile/PROFILE.yaml) in a separate DVC workspace DIR:
# the pipeline's code and dvc.yaml are copied in and the composed profile becomes that workspace's
# params.yaml, so DVC's caching there works exactly as in the main one.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
profile=$1
work=$2
shift 2
mkdir -p "$work"
rm -rf "$work/pave_core" "$work/stages"
cp -r "$root/pave_core" "$root/stages" "$work/"
find "$work/pave_core" "$work/stages" -name __pycache__ -prune -exec rm -rf {} +
cp "$root/dvc.yaml" "$work/dvc.yaml"
(cd "$root" && pave-stage params --profile "$profile" --out "$work/params.yaml" "$@")
cd "$work"
# run the copied code, so what DVC hashed is what runs, even while the checkout is being edited
export PYTHONPATH="$work${PYTHONPATH:+:$PYTHONPATH}"
[ -d .dvc ] || { dvc init -q --no-scm && dvc config core.analytics false && dvc config core.check_update false; }
pave-stage plan --rates "$root/docs/rates.json"
dvc repro
