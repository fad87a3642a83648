#!/usr/bin/env bash
# The training data of the randomised-style run (models/README.md, "Run 7"): 500 frames of every
# style family at 640x360, 160 at Kinect V2's 1920x1080 resized to 640x360 (the size the engine
# letterboxes a 1920x1080 frame to; YOLO labels are normalised, so they carry over), 240 classic
# frames, each cut to the native-scale 384x360 crops the bundled model was trained on, and one
# data.yaml over all three.
#
#   bash scripts/styles-training-data.sh OUT      (needs target/release/tapvision and .venv)
#
# N_ALL, N_KINECT and N_CLASSIC change the three counts (scripts/gpu-train.sh renders more);
# SEED (default 101) is the first set's seed, the others take SEED+1 and SEED+2: another SEED
# gives fresh frames of the same mix; TAPVISION and PYTHON name another engine binary and Python.
# The three sets render in parallel.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:?usage: styles-training-data.sh OUT}
source scripts/data-common.sh
N_ALL=${N_ALL:-500}
N_KINECT=${N_KINECT:-160}
N_CLASSIC=${N_CLASSIC:-240}
SEED=${SEED:-101}
[[ $SEED =~ ^[0-9]+$ ]] || { echo "styles-training-data.sh: SEED must be a whole number, not '$SEED'" >&2; exit 2; }
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
[ -d "$OUT/dsA" ] || nice "$T" synth --out "$OUT/dsA" --count "$N_ALL" --seed "$SEED" --size 640x360 --styles all --split 0.96 &
[ -d "$OUT/dsB" ] || nice "$T" synth --out "$OUT/dsB" --count "$N_KINECT" --seed $((SEED + 1)) --size 1920x1080 --styles all --split 0.95 &
[ -d "$OUT/dsC" ] || nice "$T" synth --out "$OUT/dsC" --count "$N_CLASSIC" --seed $((SEED + 2)) --size 640x360 --styles classic --split 0.95 &
wait_all
[ -d "$OUT/dsB640" ] || nice "$PY" - "$OUT/dsB" "$OUT/dsB640" <<'PY'
import shutil, sys
from pathlib import Path
from PIL import Image
src, dst = Path(sys.argv[1]), Path(sys.argv[2])
for split in ("train", "val"):
    (dst / "images" / split).mkdir(parents=True, exist_ok=True)
    (dst / "labels" / split).mkdir(parents=True, exist_ok=True)
    for p in sorted((src / "images" / split).iterdir()):
        Image.open(p).convert("RGB").resize((640, 360), Image.BILINEAR).save(dst / "images" / split / (p.stem + ".png"))
        shutil.copy(src / "labels" / split / (p.stem + ".txt"), dst / "labels" / split / (p.stem + ".txt"))
shutil.copy(src / "data.yaml", dst / "data.yaml")
PY
for d in dsA dsB640 dsC; do
    [ -d "$OUT/c_$d" ] || (cd python && nice "$PY" -m tapvision_train crops --data "$OUT/$d/data.yaml" --out "$OUT/c_$d" --size 384 --seed 0) &
done
wait_all
cat > "$OUT/mix.yaml" <<YAML
train: [$OUT/c_dsA/images/train, $OUT/c_dsB640/images/train, $OUT/c_dsC/images/train]
val: [$OUT/c_dsA/images/val, $OUT/c_dsB640/images/val]
nc: 4
names: {0: tapped_area, 1: trunk, 2: start_area, 3: end_area}
YAML
echo "data set: $OUT/mix.yaml"
