#!/usr/bin/env bash
# Held-out evaluation in the paper's table form: renders a synthetic set from a seed no
# training set used, runs detection + the pose pipeline with a model, and prints the paper's
# Table 3 (detection/segmentation) and Table 4 (pose), then Table 4 again from ground-truth masks
# so the network's share of the pose errors is visible.
#
#   bash scripts/eval-heldout.sh [WEIGHTS] [OUT]      (env: SEED=5000 COUNT=50 SIZE=640x360 STYLES=classic TAPVISION=)
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-models/yolov8n-rubber.safetensors}
OUT=${2:-heldout-eval}
SEED=${SEED:-5000}
COUNT=${COUNT:-50}
SIZE=${SIZE:-640x360}
# The look the bundled model was trained on; STYLES=all for the randomised families.
STYLES=${STYLES:-classic}
# TAPVISION=<binary> runs that build as it is; otherwise the release build here is brought up to date.
if [ -n "${TAPVISION:-}" ]; then
    T=$TAPVISION
else
    bash scripts/setup.sh
    cargo build --release
    T=${CARGO_TARGET_DIR:-target}/release/tapvision
fi
# pose and eval exit 2 when some frames failed or had nothing to score, which is what the tables
# count; any other failure stops the script.
tv() { "$T" "$@" || [ $? -eq 2 ]; }
[ -d "$OUT/data/frames" ] || "$T" synth --out "$OUT/data" --count "$COUNT" --seed "$SEED" --size "$SIZE" --styles "$STYLES" --split 0/100
# One detector pass at the evaluation threshold (conf 0.001, as for mAP); the pose pipeline reads
# the same detections back with its own threshold (conf 0.25, as `pose --weights`).
"$T" detect --weights "$W" --conf 0.001 --no-overlay --out "$OUT/detections" "$OUT/data/images/val"
tv pose --frames "$OUT/data/frames" --detections "$OUT/detections" --conf 0.25 --out "$OUT/poses"
tv eval --data "$OUT/data" --split all --detections "$OUT/detections" --poses "$OUT/poses" --out "$OUT/metrics"
echo
echo "Same frames from ground-truth masks:"
tv pose --frames "$OUT/data/frames" --out "$OUT/poses-gt" > /dev/null
tv eval --data "$OUT/data" --split all --poses "$OUT/poses-gt" --out "$OUT/metrics-gt"
