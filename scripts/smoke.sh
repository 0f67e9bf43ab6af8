#!/usr/bin/env bash
# Run the real dvc.yaml on the smoke profile (conf/profile/smoke.yaml) in a separate DVC workspace
# (default data/smoke): the pipeline's code and dvc.yaml are copied in and the composed profile
# becomes that workspace's params.yaml, so DVC's caching there works exactly as in the main one.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
work=${1:-$root/data/smoke}
mkdir -p "$work"
rm -rf "$work/pave_core" "$work/stages"
cp -r "$root/pave_core" "$root/stages" "$work/"
find "$work/pave_core" "$work/stages" -name __pycache__ -prune -exec rm -rf {} +
cp "$root/dvc.yaml" "$work/dvc.yaml"
(cd "$root" && pave-stage params --profile smoke --out "$work/params.yaml")
cd "$work"
[ -d .dvc ] || { dvc init -q --no-scm && dvc config core.analytics false && dvc config core.check_update false; }
dvc repro
