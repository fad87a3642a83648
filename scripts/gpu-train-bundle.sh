#!/usr/bin/env bash
# What scripts/gpu-train.sh needs on a GPU machine beside this repository, for a machine that has
# PyTorch, OpenCV, NumPy, Pillow, PyYAML and Matplotlib but no package registry and no Rust
# toolchain (docs/training-on-a-gpu.md): the stripped engine binary, xz-compressed (it renders the
# training frames there and scores the checkpoints), this machine's Vulkan loader (used there only
# where the machine has none), and the two wheels of the pins that such a machine lacks, ultralytics and
# ultralytics-thop (installed with --no-deps; polars, which ultralytics also names, is not needed by
# the companion's trainer).
#
#   bash scripts/gpu-train-bundle.sh [DIR]      (default .gpu-train, git-ignored; needs network for pip)
#
# Prints the bundle's size next to the repository's tracked files: the two travel together.
set -euo pipefail
cd "$(dirname "$0")/.."
DIR=${1:-.gpu-train}
PY=${PYTHON:-.venv/bin/python}
pin() {
    local v
    v=$(grep -i "^$1==" python/constraints.txt | cut -d= -f3)
    [ -n "$v" ] || { echo "gpu-train-bundle.sh: no pin for $1 in python/constraints.txt" >&2; exit 1; }
    echo "$v"
}
ULTRALYTICS=$(pin ultralytics)
THOP=$(pin ultralytics-thop)
if [ -e "$DIR" ] && [ -n "$(ls -A "$DIR" 2>/dev/null)" ]; then
    echo "gpu-train-bundle.sh: $DIR exists and is not empty; remove it or name another folder" >&2
    exit 2
fi
mkdir -p "$DIR/wheels"
W=$(mktemp -d)
trap 'rm -rf "$W"' EXIT
cargo build --release --quiet --bin tapvision
strip -o "$W/tapvision" "${CARGO_TARGET_DIR:-target}/release/tapvision"
# Python's lzma writes the .xz (xz-utils is not on every minimal machine).
"$PY" -c 'import lzma, shutil, sys; shutil.copyfileobj(open(sys.argv[1], "rb"), lzma.open(sys.argv[2], "wb", preset=9))' \
    "$W/tapvision" "$DIR/tapvision.xz"
"$PY" -m pip download --quiet --no-deps --only-binary=:all: --no-cache-dir -d "$DIR/wheels" \
    "ultralytics==$ULTRALYTICS" "ultralytics-thop==$THOP"
source scripts/vulkan-env.sh
LOADER=null
if lib=$(lib_path libvulkan.so.1); then
    lib=$(readlink -f "$lib")
    mkdir -p "$DIR/lib"
    cp "$lib" "$DIR/lib/libvulkan.so.1"
    LOADER="\"$(basename "$lib")\""
fi
COMMIT=$(git rev-parse HEAD 2>/dev/null || echo unknown)
DIRTY=$([ -z "$(git status --porcelain --untracked-files=no 2>/dev/null)" ] && echo false || echo true)
cat > "$DIR/manifest.json" <<JSON
{"schema": "tapvision-gpu-train-bundle/1", "commit": "$COMMIT", "dirty": $DIRTY,
 "ultralytics": "$ULTRALYTICS", "ultralytics_thop": "$THOP", "vulkan_loader": $LOADER,
 "tapvision_sha256": "$(sha256sum "$DIR/tapvision.xz" | cut -d' ' -f1)"}
JSON
bundle=$(du -sb "$DIR" | cut -f1)
tracked=$(git ls-files -z | xargs -0 stat -c %s 2>/dev/null | awk '{s += $1} END {print s + 0}')
echo "bundle $DIR: $((bundle / 1024)) KiB; with the repository's tracked files $(((bundle + tracked) / 1048576)) MiB"
