#!/usr/bin/env bash
# Builds the GPU-check bundle (issue #17; docs/benchmarks.md, "GPU check"): a folder with the
# release binary, the bundled model, the same weights as ncnn param/bin and as TorchScript, ncnn
# wheels, synthetic frames and the runner, which scripts/gpu-check.sh runs on a GPU machine.
#
#   cargo build --release
#   bash scripts/gpu-bundle.sh target/gpu-bundle            # then copy the folder to the GPU machine
#   bash scripts/gpu-bundle.sh OUT --overwrite --pythons 311,312 --wheels DIR
#
# It picks the Python as the other scripts do ($PYTHON, else the repo's virtual environment
# ${TAPVISION_VENV:-.venv}, else python3; it needs torch, ultralytics, pnnx, ncnn and the companion,
# i.e. `pip install -c python/constraints.txt -e "./python[peers]"`) and passes
# --tapvision target/release/tapvision unless you give --tapvision yourself. The ncnn wheels come
# from the package registry (pip download) unless --wheels names a folder that has them.
# Every argument goes to scripts/gpu-bundle.py (see its --help).
set -euo pipefail
source "$(dirname "$0")/peer-python.sh"
args=("$@")
if [ "$has_tapvision" = 0 ]; then
    args=(--tapvision "$repo/target/release/tapvision" "${args[@]}")
fi
exec "$py" "$here/gpu-bundle.py" "${args[@]}"
