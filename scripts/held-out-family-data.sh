#!/usr/bin/env bash
# The held-out-family protocol's data (models/README.md, "Held-out style family"): a training set
# drawn from every style family but one, and evaluation sets the training never saw — one where
# only the held-out family varies (every other family classic), one of every family, and one
# classic. Train on OUT/train.yaml; evaluate the model on OUT/eval-FAMILY, OUT/eval-all and
# OUT/eval-classic with `tapvision eval`, whose tables have a row per `family:kind` as well.
#
#   bash scripts/held-out-family-data.sh OUT FAMILY   (needs target/release/tapvision and .venv)
#
# N_STYLES and N_CLASSIC change the training counts, N_EVAL the evaluation sets' (0: none; the
# sets are rendered in parallel); TAPVISION and PYTHON as in scripts/data-common.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:?usage: held-out-family-data.sh OUT FAMILY}
HELD=${2:?usage: held-out-family-data.sh OUT FAMILY}
source scripts/style-families.sh
is_family "$HELD" || { echo "held-out-family-data.sh: unknown family '$HELD' (one of: $FAMILIES)" >&2; exit 2; }
TRAINED=$(for f in $FAMILIES; do [ "$f" = "$HELD" ] || printf '%s,' "$f"; done)
TRAINED=${TRAINED%,}
source scripts/data-common.sh
N_STYLES=${N_STYLES:-400}
N_CLASSIC=${N_CLASSIC:-160}
N_EVAL=${N_EVAL:-50}
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
# Seeds 111-113 for training, 6100-6102 for evaluation: no frame is shared with the other sets of
# models/README.md (seeds 101-103, 121-123, 5000, 6000, 6001).
[ -d "$OUT/train-styles" ] || nice "$T" synth --out "$OUT/train-styles" --count "$N_STYLES" --seed 111 --size 640x360 --styles "$TRAINED" --split 0.95 &
[ -d "$OUT/train-classic" ] || nice "$T" synth --out "$OUT/train-classic" --count "$N_CLASSIC" --seed 112 --size 640x360 --styles classic --split 0.95 &
if [ "$N_EVAL" -gt 0 ]; then
    [ -d "$OUT/eval-$HELD" ] || nice "$T" synth --out "$OUT/eval-$HELD" --count "$N_EVAL" --seed 6100 --size 640x360 --styles "$HELD" --split 0 &
    [ -d "$OUT/eval-all" ] || nice "$T" synth --out "$OUT/eval-all" --count "$N_EVAL" --seed 6101 --size 640x360 --styles all --split 0 &
    [ -d "$OUT/eval-classic" ] || nice "$T" synth --out "$OUT/eval-classic" --count "$N_EVAL" --seed 6102 --size 640x360 --styles classic --split 0 &
fi
wait_all
for d in train-styles train-classic; do
    [ -d "$OUT/c_$d" ] || (cd python && nice "$PY" -m tapvision_train crops --data "$OUT/$d/data.yaml" --out "$OUT/c_$d" --size 384 --seed 0) &
done
wait_all
cat > "$OUT/train.yaml" <<YAML
# Every style family but '$HELD' ($TRAINED), and classic frames.
train: [$OUT/c_train-styles/images/train, $OUT/c_train-classic/images/train]
val: [$OUT/c_train-styles/images/val]
nc: 4
names: {0: tapped_area, 1: trunk, 2: start_area, 3: end_area}
YAML
echo "training set (without $HELD): $OUT/train.yaml"
