#!/usr/bin/env bash
# Thin wrapper around scripts/bench-peers.py (the side-by-side peer benchmark, docs/benchmarks.md).
#
#   bash scripts/bench-peers.sh                                   # full table: seg, p2, rubber at 640x640 and 384x640
#   bash scripts/bench-peers.sh --models seg --imgsz 320 --runs 1 # a quick, quiet check
#
# It picks the Python as the other scripts do ($PYTHON, else the repo's virtual environment
# ${TAPVISION_VENV:-.venv}, else python3) and, unless you pass --tapvision yourself, benchmarks
# the release binary target/release/tapvision when it has been built (`cargo build --release`).
# Every other argument goes to bench-peers.py unchanged (see its --help).
set -euo pipefail
source "$(dirname "$0")/peer-python.sh"
args=("$@")
if [ "$has_tapvision" = 0 ] && [ -x "$repo/target/release/tapvision" ]; then
    args=(--tapvision "$repo/target/release/tapvision" "${args[@]}")
fi
exec "$py" "$here/bench-peers.py" "${args[@]}"
