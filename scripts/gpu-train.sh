#!/usr/bin/env bash
# Retrain YOLOv8n-rubber on randomised frames on one GPU, inside a fixed wall-clock budget, from
# this repository and the bundle of scripts/gpu-train-bundle.sh (docs/training-on-a-gpu.md).
#
#   bash scripts/gpu-train.sh --out DIR [--bundle .gpu-train] [--minutes 9] [--held-out background]
#                             [--runs styles,held-out] [--candidates 5] [--no-select] [--python python3]
#                             [--dry-run]
#
# On the GPU machine it renders the training sets with the bundled engine binary
# (scripts/styles-training-data.sh for the candidate bundled model, scripts/held-out-family-data.sh
# for the held-out-family protocol), cuts them to native-scale crops and fine-tunes the bundled
# model on each set, both runs at once on the one GPU, each with half the CPU cores for its data
# loader and the time left before the deadline. Each run keeps its epoch checkpoints, and where the
# engine finds a Vulkan GPU there, `tapvision_train select` chooses among best.pt and up to
# --candidates - 1 of the later epochs by the engine's pose success on selection sets (seeds
# 7100-7103, which no training or evaluation set uses); elsewhere best.pt (validation fitness) is
# kept. DIR receives, and nothing else:
#   yolov8n-rubber-styles.safetensors      every style family + classic (the candidate bundled model)
#   yolov8n-rubber-no-FAMILY.safetensors   every family but FAMILY + classic (held-out protocol)
#   results-styles.csv, results-no-FAMILY.csv   ultralytics' per-epoch metrics
#   gpu-train.log, summary.json            what ran, for how long, how each run ended, which
#                                          checkpoint each file is and every candidate's score
# Evaluate the weights with scripts/eval-heldout.sh on the sets the protocol names.
#
# --dry-run runs the same steps on the CPU with a few frames, tiny images and two epochs (under two
# minutes on two cores): the check that the path works before a GPU machine is spent on it.
# Exit status: 0 when every run exported its weights, 1 when a run or a step failed, 2 on bad
# arguments.
set -euo pipefail
cd "$(dirname "$0")/.."
REPO=$PWD
usage() { sed -n '4,6p' "$0" | sed 's/^# *//' >&2; exit 2; }
OUT="" BUNDLE=.gpu-train MINUTES=9 HELD=background RUNS=styles,held-out PY="" DRY=0 CANDIDATES=5 SELECT=1
while [ $# -gt 0 ]; do
    case $1 in
        --out) OUT=${2:?}; shift 2 ;;
        --bundle) BUNDLE=${2:?}; shift 2 ;;
        --minutes) MINUTES=${2:?}; shift 2 ;;
        --held-out) HELD=${2:?}; shift 2 ;;
        --runs) RUNS=${2:?}; shift 2 ;;
        --python) PY=${2:?}; shift 2 ;;
        --candidates) CANDIDATES=${2:?}; shift 2 ;;
        --no-select) SELECT=0; shift ;;
        --dry-run) DRY=1; shift ;;
        -h|--help) usage ;;
        *) echo "gpu-train.sh: unknown argument '$1'" >&2; usage ;;
    esac
done
[ -n "$OUT" ] || { echo "gpu-train.sh: --out DIR is required" >&2; usage; }
[[ $MINUTES =~ ^[0-9]+$ ]] && [ "$MINUTES" -ge 2 ] || { echo "gpu-train.sh: --minutes must be a whole number >= 2" >&2; exit 2; }
[[ $CANDIDATES =~ ^[0-9]+$ ]] && [ "$CANDIDATES" -ge 1 ] || { echo "gpu-train.sh: --candidates must be a whole number >= 1" >&2; exit 2; }
source scripts/style-families.sh
is_family "$HELD" || { echo "gpu-train.sh: unknown --held-out family '$HELD' (one of: $FAMILIES)" >&2; exit 2; }
for r in ${RUNS//,/ }; do
    case $r in styles|held-out) ;; *) echo "gpu-train.sh: unknown run '$r' (styles, held-out)" >&2; exit 2 ;; esac
done
for f in "$BUNDLE/tapvision.xz" "$BUNDLE/manifest.json"; do
    [ -f "$f" ] || { echo "gpu-train.sh: $f missing: build the bundle with scripts/gpu-train-bundle.sh" >&2; exit 2; }
done
if [ -e "$OUT" ] && [ -n "$(ls -A "$OUT" 2>/dev/null)" ]; then
    echo "gpu-train.sh: $OUT exists and is not empty; name a new folder" >&2
    exit 2
fi
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
BUNDLE=$(cd "$BUNDLE" && pwd)
[ -n "$PY" ] || { [ "$DRY" = 1 ] && PY=$REPO/.venv/bin/python || PY=python3; }
START=$(date +%s)
DEADLINE=$((START + MINUTES * 60))
# Kept out of the training time: the trainer's own set-up (caching the crops, building the model;
# ultralytics' time= starts counting after it), the final validation, the export and the summary.
RESERVE_S=120
# A run still going this close to the deadline is stopped, and its last checkpoint exported.
STOP_S=30
# Kept for choosing among the checkpoints by pose success (a few seconds per candidate on a GPU),
# and the least time left at which a selection is still started.
SELECT_S=75 SELECT_MIN_S=20
[ "$DRY" = 1 ] && SELECT_S=0 # the dry run's epochs are counted, not timed
W=$(mktemp -d "${TMPDIR:-/tmp}/gpu-train.XXXXXX")
LOG=$OUT/gpu-train.log
log() { echo "[$(($(date +%s) - START)) s] $*" | tee -a "$LOG"; }
declare -A STAGE_S=()
stage_start=$START
stage_end() { local now; now=$(date +%s); STAGE_S[$1]=$((now - stage_start)); stage_start=$now; }

# The companion, with polars made unimportable: a machine without a package registry has none, and
# the dry run must take the path that machine takes. GUARD, when set, is a `timeout` prefix.
COMPANION='import runpy, sys
sys.modules["polars"] = None
sys.argv[0] = "tapvision_train"
runpy.run_module("tapvision_train", run_name="__main__", alter_sys=True)'
GUARD=()
companion() { (cd "$REPO/python" && "${GUARD[@]}" "$PY" -c "$COMPANION" "$@"); }

log "gpu-train: out $OUT, budget $MINUTES min, runs $RUNS, held-out family $HELD, dry run $DRY, python $PY"
command -v nvidia-smi >/dev/null && nvidia-smi -L 2>&1 | tee -a "$LOG" || true
df -h /dev/shm 2>&1 | tail -n 1 | sed 's/^/shared memory: /' | tee -a "$LOG" || true # data-loader workers pass batches through it
# Python's lzma, as gpu-train-bundle.sh wrote it: xz-utils is not on every minimal machine.
"$PY" -c 'import lzma, shutil, sys; shutil.copyfileobj(lzma.open(sys.argv[1]), open(sys.argv[2], "wb"))' \
    "$BUNDLE/tapvision.xz" "$W/tapvision"
chmod +x "$W/tapvision"
"$W/tapvision" --version | tee -a "$LOG"
if [ -n "$(ls "$BUNDLE"/wheels/*.whl 2>/dev/null)" ]; then
    "$PY" -m pip install --quiet --no-index --no-deps --no-compile --no-cache-dir --target "$W/site" "$BUNDLE"/wheels/*.whl
fi
export PYTHONPATH="$W/site:$REPO/python${PYTHONPATH:+:$PYTHONPATH}"
export YOLO_OFFLINE=1 YOLO_CONFIG_DIR="$W/ultralytics-settings" YOLO_VERBOSE=False
export PYTHONUNBUFFERED=1 # a run stopped at the deadline keeps its last lines in the log
export TAPVISION="$W/tapvision" PYTHON="$PY"
"$PY" -c 'import torch, ultralytics; print("torch", torch.__version__, "cuda", torch.cuda.is_available(), "ultralytics", ultralytics.__version__)' | tee -a "$LOG"
# The engine's network and pose run only for the selection: where it finds no Vulkan GPU (a CPU
# driver is too slow for it, except in the dry run), best.pt is kept and the time goes to training.
SELECT_WHY="--no-select"
if [ "$SELECT" = 1 ]; then
    source scripts/vulkan-env.sh
    vulkan_env "$BUNDLE/lib" "$W"
    log "Vulkan: $vk_setup"
    if ! "$W/tapvision" bench --weights models/yolov8n-rubber.safetensors --imgsz 64 --runs 1 --warmup 0 --json "$W/probe.json" > "$W/probe.log" 2>&1; then
        SELECT=0 SELECT_WHY="the engine found no Vulkan device: $(tail -n 1 "$W/probe.log")"
    else
        ADAPTER=$("$PY" -c 'import json, sys; print(json.load(open(sys.argv[1]))["adapter"])' "$W/probe.json")
        log "engine adapter: $ADAPTER"
        if [ "$DRY" = 0 ] && [[ $ADAPTER == *"(Cpu,"* ]]; then
            SELECT=0 SELECT_WHY="the engine's only Vulkan device is a CPU driver ($ADAPTER)"
        fi
    fi
fi
if [ "$SELECT" = 1 ]; then
    log "checkpoints chosen by pose success among up to $CANDIDATES per run"
else
    SELECT_S=0 # nothing to keep time for
    log "no selection ($SELECT_WHY): each run keeps best.pt"
fi
stage_end setup

if [ "$DRY" = 1 ]; then
    # Two epochs, so that the selection has two checkpoints to choose from; DRY_EPOCHS: more epochs
    # than --minutes allows tests the stop at the deadline.
    DEVICE=cpu IMGSZ=96 BATCH=4 WORKERS=0 TRAIN_ARGS=(--epochs "${DRY_EPOCHS:-2}")
    export N_ALL=25 N_KINECT=2 N_CLASSIC=4 N_STYLES=20 # at least one validation frame each
else
    "$PY" -c 'import sys, torch; sys.exit(0 if torch.cuda.is_available() else 1)' ||
        { log "no CUDA device for torch: run with --dry-run to check the path on a CPU"; exit 1; }
    DEVICE=0 IMGSZ=384 BATCH=32 TRAIN_ARGS=()
    NRUNS=$(echo "${RUNS//,/ }" | wc -w)
    WORKERS=$(($(nproc) / NRUNS - 1))
    [ "$WORKERS" -ge 1 ] || WORKERS=1
    # About 1,600 core-seconds of rendering; each run sees ~2,500 crops (docs/training-on-a-gpu.md).
    export N_ALL=${N_ALL:-2000} N_KINECT=${N_KINECT:-200} N_CLASSIC=${N_CLASSIC:-600} N_STYLES=${N_STYLES:-1400}
fi
export N_EVAL=0 # the evaluation sets are rendered where the weights are evaluated
if [ "$DRY" = 1 ]; then
    S_ALL=2 S_CLASSIC=1 S_1080=0 S_HELD=2
else
    S_ALL=${S_ALL:-40} S_CLASSIC=${S_CLASSIC:-20} S_1080=${S_1080:-10} S_HELD=${S_HELD:-40}
fi
[ "$SELECT" = 1 ] || S_ALL=0 S_CLASSIC=0 S_1080=0 S_HELD=0

log "rendering: styles $N_ALL + kinect $N_KINECT + classic $N_CLASSIC; held-out $N_STYLES + classic $N_CLASSIC"
pids=()
[[ ,$RUNS, == *,styles,* ]] && { bash scripts/styles-training-data.sh "$W/styles" > "$W/data-styles.log" 2>&1 & pids+=($!); }
[[ ,$RUNS, == *,held-out,* ]] && { bash scripts/held-out-family-data.sh "$W/held-out" "$HELD" > "$W/data-held-out.log" 2>&1 & pids+=($!); }
# The selection sets: select_set RUN NAME COUNT SEED SIZE STYLES.
declare -A SETS=()
select_set() {
    [ "$3" -gt 0 ] || return 0
    SETS[$1]+="${SETS[$1]:+ }$W/select/$2"
    nice "$W/tapvision" synth --out "$W/select/$2" --count "$3" --seed "$4" --size "$5" --styles "$6" --split 0 \
        > "$W/data-select-$2.log" 2>&1 &
    pids+=($!)
}
if [[ ,$RUNS, == *,styles,* ]]; then
    select_set styles all $S_ALL 7101 640x360 all
    select_set styles classic $S_CLASSIC 7102 640x360 classic
    select_set styles kinect $S_1080 7103 1920x1080 all
fi
[[ ,$RUNS, == *,held-out,* ]] && select_set held-out "$HELD" $S_HELD 7100 640x360 "$HELD"
rc=0
for p in "${pids[@]}"; do wait "$p" || rc=$?; done
if [ "$rc" != 0 ]; then
    log "rendering the training sets failed (status $rc):"
    tail -n 20 "$W"/data-*.log | tee -a "$LOG"
    exit 1
fi
stage_end data

declare -A DATA=([styles]=$W/styles/mix.yaml [held-out]=$W/held-out/train.yaml)
declare -A NAME=([styles]=styles [held-out]=no-$HELD)
if [ "$DRY" = 0 ]; then
    left=$((DEADLINE - $(date +%s) - RESERVE_S - SELECT_S))
    [ "$left" -ge 60 ] || { log "only $left s left for training after the data: raise --minutes"; exit 1; }
    HOURS=$(awk -v s="$left" 'BEGIN { printf "%.4f", s / 3600 }')
    TRAIN_ARGS=(--epochs 300 --patience 300 "time=$HOURS" amp=False)
    log "training for $left s each ($HOURS h)"
fi
# Every epoch's checkpoint is kept for the selection.
[ "$SELECT" = 1 ] && TRAIN_ARGS+=(save_period=1)
declare -A PID=()
stop_in=$((DEADLINE - $(date +%s) - STOP_S - SELECT_S))
GUARD=(timeout -s TERM "$((stop_in > 1 ? stop_in : 1))") # (timeout 0 would mean none)
for r in ${RUNS//,/ }; do
    n=${NAME[$r]}
    companion finetune --data "${DATA[$r]}" --imgsz "$IMGSZ" --batch "$BATCH" --workers "$WORKERS" \
        --device "$DEVICE" --lr0 0.004 --seed 0 --no-plots --blur 0.2 --noise 0.2 \
        --project "$W/runs" --name "$n" --exist-ok --export "$OUT/yolov8n-rubber-$n.safetensors" \
        "${TRAIN_ARGS[@]}" cache=ram > "$W/train-$n.log" 2>&1 &
    PID[$r]=$!
done
GUARD=()
declare -A RC=() FROM=()
for r in ${RUNS//,/ }; do
    n=${NAME[$r]}
    RC[$r]=0
    wait "${PID[$r]}" || RC[$r]=$?
    [ -f "$W/runs/$n/results.csv" ] && cp "$W/runs/$n/results.csv" "$OUT/results-$n.csv"
    log "run $n ended with status ${RC[$r]}; last lines:"
    tail -n 5 "$W/train-$n.log" | tee -a "$LOG"
    last=$W/runs/$n/weights/last.pt
    if [ "${RC[$r]}" != 0 ] && [ ! -f "$OUT/yolov8n-rubber-$n.safetensors" ] && [ -f "$last" ]; then
        # A run stopped or broken part-way still has its last epoch's weights: bring them back.
        if companion export "$last" "$OUT/yolov8n-rubber-$n.safetensors" --imgsz 640 >> "$W/train-$n.log" 2>&1; then
            FROM[$r]=last.pt
            log "run $n: exported its last checkpoint instead"
        fi
    fi
done
stage_end train

# Each run's checkpoint chosen by pose success, both runs at once, inside the deadline; a selection
# that fails or is stopped leaves the weights exported above.
jstr() { "$PY" -c 'import json, sys; print(json.dumps(sys.argv[1]))' "$1"; }
declare -A SEL_JSON=() SEL_NOTE=() SPID=()
sel_left=$((DEADLINE - $(date +%s) - 10))
for r in ${RUNS//,/ }; do
    n=${NAME[$r]}
    if [ "$SELECT" = 0 ]; then SEL_NOTE[$r]=$SELECT_WHY; continue; fi
    if [ ! -d "$W/runs/$n/weights" ]; then SEL_NOTE[$r]="the run saved no checkpoint"; continue; fi
    if [ -z "${SETS[$r]:-}" ]; then SEL_NOTE[$r]="no selection set"; continue; fi
    if [ "$sel_left" -lt "$SELECT_MIN_S" ]; then SEL_NOTE[$r]="skipped: only $sel_left s left"; continue; fi
    GUARD=(timeout -s TERM "$sel_left")
    # shellcheck disable=SC2086 # SETS[$r] is a list of folders
    companion select "$W/runs/$n" --sets ${SETS[$r]} --max "$CANDIDATES" --imgsz 640 --engine "$W/tapvision" \
        --out "$W/chosen-$n.safetensors" --work "$W/select-$n" --report "$W/select-$n.json" > "$W/select-$n.log" 2>&1 &
    SPID[$r]=$!
done
GUARD=()
for r in ${RUNS//,/ }; do
    [ -n "${SPID[$r]:-}" ] || { log "run ${NAME[$r]}: no selection (${SEL_NOTE[$r]})"; continue; }
    n=${NAME[$r]} src=0
    wait "${SPID[$r]}" || src=$?
    log "selection for run $n ended with status $src; last lines:"
    tail -n 8 "$W/select-$n.log" | tee -a "$LOG"
    if [ "$src" = 0 ]; then
        mv -f "$W/chosen-$n.safetensors" "$OUT/yolov8n-rubber-$n.safetensors"
        SEL_JSON[$r]=$(cat "$W/select-$n.json")
        FROM[$r]=$("$PY" -c 'import json, sys; r = json.load(open(sys.argv[1]))
print(next(c["checkpoint"] for c in r["candidates"] if c["label"] == r["chosen"]))' "$W/select-$n.json")
    else
        SEL_NOTE[$r]="the selection failed or was stopped (status $src); the weights are ${FROM[$r]:-best.pt}"
    fi
done
stage_end select

failed=0
runs_json=""
for r in ${RUNS//,/ }; do
    n=${NAME[$r]}
    w=$OUT/yolov8n-rubber-$n.safetensors
    [ "${RC[$r]}" = 0 ] && [ -f "$w" ] || failed=1
    runs_json+="${runs_json:+, }\"$n\": {\"status\": ${RC[$r]}, \"weights\": $([ -f "$w" ] && echo "\"$(basename "$w")\"" || echo null), \"from\": $([ -f "$w" ] && echo "\"${FROM[$r]:-best.pt}\"" || echo null),"
    runs_json+=" \"selection\": ${SEL_JSON[$r]:-null}, \"selection_note\": $([ -n "${SEL_NOTE[$r]:-}" ] && jstr "${SEL_NOTE[$r]}" || echo null)}"
done
if [ "$DRY" = 1 ]; then
    # The exported weights must load in the engine that will run them.
    for r in ${RUNS//,/ }; do
        w=$OUT/yolov8n-rubber-${NAME[$r]}.safetensors
        if [ -f "$w" ] && ! "$W/tapvision" info --weights "$w" > "$W/info.txt" 2>&1; then
            log "the engine cannot read $w: $(tail -n 1 "$W/info.txt")"
            failed=1
        fi
    done
fi
stage_end finish
stages_json=""
for k in setup data train select finish; do stages_json+="${stages_json:+, }\"$k\": ${STAGE_S[$k]:-null}"; done
cat > "$OUT/summary.json" <<JSON
{"schema": "tapvision-gpu-train/1", "bundle": $(cat "$BUNDLE/manifest.json"),
 "dry_run": $([ "$DRY" = 1 ] && echo true || echo false), "minutes": $MINUTES, "held_out": "$HELD",
 "counts": {"styles": $N_ALL, "kinect": $N_KINECT, "classic": $N_CLASSIC, "held_out_styles": $N_STYLES},
 "imgsz": $IMGSZ, "batch": $BATCH, "workers_per_run": $WORKERS, "stage_s": {$stages_json},
 "selection": {"on": $([ "$SELECT" = 1 ] && echo true || echo false), "why_not": $([ "$SELECT" = 1 ] && echo null || jstr "$SELECT_WHY"), "candidates": $CANDIDATES,
  "frames": {"all": $S_ALL, "classic": $S_CLASSIC, "kinect": $S_1080, "held_out": $S_HELD}},
 "runs": {$runs_json}, "ok": $([ "$failed" = 0 ] && echo true || echo false)}
JSON
log "done in $(($(date +%s) - START)) s; ok: $([ "$failed" = 0 ] && echo yes || echo no)"
rm -rf "$W"
exit "$failed"
