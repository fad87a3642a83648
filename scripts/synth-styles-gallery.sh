#!/usr/bin/env bash
# Regenerate docs/synth-styles.jpg: one frame of each style family of `tapvision synth`
# (classic, each family alone, and all), colour only, captioned with the family and the kinds
# drawn. Usage: scripts/synth-styles-gallery.sh [OUT] [SEED]  (from the repository root; needs
# a built tapvision: TAPVISION=path/to/tapvision, default target/release/tapvision).
set -euo pipefail
out=${1:-docs/synth-styles.jpg}
seed=${2:-4}
bin=${TAPVISION:-${CARGO_TARGET_DIR:-target}/release/tapvision}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
args=()
for s in classic bark panel marks background light camera geometry all; do
    "$bin" synth --out "$tmp/$s" --count 1 --seed "$seed" --size 960x540 --styles "$s" >/dev/null
    args+=(--data "$tmp/$s")
done
"$bin" gallery --plain "${args[@]}" --count 1 --cols 3 --tile 480 --out "$out"
