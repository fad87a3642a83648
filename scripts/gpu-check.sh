#!/usr/bin/env bash
# GPU check (issue #17): tapvision against ncnn Vulkan and PyTorch CUDA eager on one GPU, and the
# whole frame (detect + pose) per stage, from a self-contained bundle, into ONE JSON file.
#
#   bash gpu-check.sh --out gpu-check.json                        # inside a bundle, on the GPU machine
#   bash scripts/gpu-check.sh --bundle DIR --out result.json      # from the repository
#   bash scripts/gpu-check.sh --bundle DIR --quick --budget 900 --timeout-scale 4 --out dry.json
#                                                                 # a dry run on lavapipe
#
# The bundle comes from scripts/gpu-bundle.sh (docs/benchmarks.md, "GPU check"). The machine needs
# the bundle, bash and coreutils (timeout), a Vulkan driver, and a Python with PyTorch (CUDA) and
# numpy; no package registry: ncnn comes from the bundle's wheel, installed into a private folder.
#
# Every step runs under its own timeout, cut to what is left of --budget (default 450 s, so the
# whole run stays under 8 minutes); a step that fails or runs out of time records its error and
# exit status and the others still run. The JSON is always written (by gpu-check.py assemble, or
# a minimal one by this script if that fails). Exit status: 0 every required step ran, 1 a
# required step failed, 2 bad arguments or no bundle, 3 the JSON could only be written in its
# minimal form.
#
# Options:
#   --bundle DIR        the bundle (default: this script's folder when it holds manifest.json)
#   --out FILE          the JSON (default: gpu-check.json in the current folder)
#   --runs N            timed runs per measurement (default 50; --quick: 2)
#   --warmup N          untimed runs first (default 10; --quick: 1)
#   --quick             few runs: a dry run of the script, not a benchmark
#   --budget S          seconds for all steps together (default 450)
#   --timeout-scale F   multiply every step's own timeout (default 1; slow software Vulkan: 4)
#   --python PY         the Python with torch (default: $PYTHON, else python3)
#   --kernels K         set TAPVISION_KERNELS=K (gpu | lavapipe) for the tapvision steps
#                       (default: the variable as it is set, else the binary's own choice)
#   --keep-work DIR     keep every step's raw output in DIR (default: a temporary folder, removed)
set -uo pipefail

here="$(cd "$(dirname "$0")" && pwd)"
bundle=""
out="gpu-check.json"
runs=""
warmup=""
quick=0
budget=450
scale=1
py="${PYTHON:-python3}"
kernels="${TAPVISION_KERNELS:-}"
keep=""

die() { echo "gpu-check: $*" >&2; exit 2; }
while [ $# -gt 0 ]; do
    case "$1" in
        --bundle) bundle="${2:?}"; shift 2 ;;
        --out) out="${2:?}"; shift 2 ;;
        --runs) runs="${2:?}"; shift 2 ;;
        --warmup) warmup="${2:?}"; shift 2 ;;
        --quick) quick=1; shift ;;
        --budget) budget="${2:?}"; shift 2 ;;
        --timeout-scale) scale="${2:?}"; shift 2 ;;
        --python) py="${2:?}"; shift 2 ;;
        --kernels) kernels="${2:?}"; shift 2 ;;
        --keep-work) keep="${2:?}"; shift 2 ;;
        -h|--help) sed -n '2,/^set -uo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
        *) die "unknown argument '$1' (see --help)" ;;
    esac
done
if [ -z "$bundle" ]; then
    [ -f "$here/manifest.json" ] || die "no --bundle given and $here is not a bundle (no manifest.json)"
    bundle="$here"
fi
[ -f "$bundle/manifest.json" ] || die "--bundle $bundle: no manifest.json (build it with scripts/gpu-bundle.sh)"
bundle="$(cd "$bundle" && pwd)"
if [ "$quick" = 1 ]; then runs="${runs:-2}"; warmup="${warmup:-1}"; fi
runs="${runs:-50}"
warmup="${warmup:-10}"
case "$runs$warmup$budget" in *[!0-9]*) die "--runs, --warmup and --budget take whole numbers" ;; esac
[ "$runs" -ge 1 ] || die "--runs must be >= 1"
command -v timeout >/dev/null || die "needs coreutils' timeout"
case "$out" in /*) ;; *) out="$PWD/$out" ;; esac
mkdir -p "$(dirname "$out")" || die "cannot create the folder of --out $out"

# gpu-check.py and bench-peers.py: next to this script (in a bundle and in the repository alike)
helper="$here/gpu-check.py"
[ -f "$helper" ] || helper="$bundle/gpu-check.py"
tv="$bundle/bin/tapvision"
weights="$bundle/models/yolov8n-rubber.safetensors"

if [ -n "$keep" ]; then
    work="$keep"; mkdir -p "$work" || die "cannot create --keep-work $keep"
    case "$work" in /*) ;; *) work="$PWD/$work" ;; esac
    rm -rf "$work/steps" "$work/images" "$work/detect" "$work/pose-geometry" "$work/pose-whole"
else
    work="$(mktemp -d "${TMPDIR:-/tmp}/gpu-check.XXXXXX")"
    trap 'rm -rf "$work"' EXIT
fi
mkdir -p "$work/steps"
started_utc="$(date -u +%Y-%m-%dT%H:%M:%SZ)"
load_start="$(cut -d' ' -f1-3 /proc/loadavg 2>/dev/null | tr ' ' ',')"
reserve=20  # seconds kept for assembling the JSON
SECONDS=0

log() { echo "[gpu-check $(printf '%3d' "$SECONDS")s] $*" >&2; }
jstr() {  # a JSON string
    local s="${1//\\/\\\\}"
    s="${s//\"/\\\"}"; s="${s//$'\n'/\\n}"; s="${s//$'\t'/\\t}"; s="${s//$'\r'/}"
    printf '"%s"' "$s"
}

# ---- Vulkan: the bundled loader where the machine has none, an NVIDIA ICD where only the driver is
source "$(dirname "${BASH_SOURCE[0]}")/vulkan-env.sh"
vulkan_env "$bundle/lib" "$work"
tv_env=()
[ -n "$kernels" ] && tv_env=(env "TAPVISION_KERNELS=$kernels")

# ---- one step: run_step NAME KIND REQUIRED TIMEOUT CMD... (@STEP@ in CMD = the step's folder).
# ---- Extra fields for its record: M_SIZE, M_PREC, M_OUTDIR; FB_PAT + FB_CMD: when the command
# ---- fails with FB_PAT in its stderr, FB_CMD runs instead (within the same timeout).
step_no=0
M_SIZE="" M_PREC="" M_OUTDIR="" FB_PAT="" FB_CMD=()
failed_required=0
run_step() {
    local name="$1" kind="$2" required="$3" tmo="$4"; shift 4
    step_no=$((step_no + 1))
    local d; d="$work/steps/$(printf '%02d' "$step_no")-$name"
    mkdir -p "$d"
    local args=() a
    for a in "$@"; do args+=("${a//@STEP@/$d}"); done
    local t left skipped="" fallback="" rc=0
    t=$(awk -v t="$tmo" -v s="$scale" 'BEGIN { printf "%d", t * s }')
    left=$((budget - SECONDS - reserve))
    [ "$t" -gt "$left" ] && t="$left"
    local t0 t1
    t0=$(date +%s.%N)
    if [ "$t" -lt 5 ]; then
        skipped="time budget spent"
        rc=""
        log "$name: skipped ($skipped)"
    else
        log "$name (timeout ${t}s): ${args[*]}"
        timeout -k 5 "$t" "${args[@]}" >"$d/stdout" 2>"$d/stderr" </dev/null
        rc=$?
        if [ "$rc" != 0 ] && [ -n "$FB_PAT" ] && grep -q -- "$FB_PAT" "$d/stderr"; then
            local used rest
            used=$(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%d", b - a }')
            rest=$((t - used))
            fallback="rejected ($(grep -m1 -- "$FB_PAT" "$d/stderr" | head -c 200)); ran without it: ${FB_CMD[*]}"
            mv "$d/stderr" "$d/stderr.first"
            if [ "$rest" -ge 5 ]; then
                log "$name: the binary rejects the flag; again without it"
                timeout -k 5 "$rest" "${FB_CMD[@]}" >"$d/stdout" 2>"$d/stderr" </dev/null
                rc=$?
                args=("${FB_CMD[@]}")
            fi
        fi
        echo "$rc" >"$d/rc"
    fi
    t1=$(date +%s.%N)
    awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.3f\n", b - a }' >"$d/wall_s"
    {
        printf '{"kind": %s, "required": %s, "timeout_s": %s, "cmd": %s' \
            "$(jstr "$kind")" "$required" "$t" "$(jstr "${args[*]}")"
        [ -n "$M_SIZE" ] && printf ', "size": %s' "$(jstr "$M_SIZE")"
        [ -n "$M_PREC" ] && printf ', "precision": %s' "$(jstr "$M_PREC")"
        [ -n "$M_OUTDIR" ] && printf ', "out_dir": %s' "$(jstr "$M_OUTDIR")"
        [ -n "$skipped" ] && printf ', "skipped": %s' "$(jstr "$skipped")"
        [ -n "$fallback" ] && printf ', "fallback": %s' "$(jstr "$fallback")"
        printf '}\n'
    } >"$d/meta.json"
    if [ -n "$rc" ]; then
        if [ "$rc" = 0 ]; then
            log "$name: exit 0 ($(cat "$d/wall_s") s)"
        else
            log "$name: exit $rc ($(cat "$d/wall_s") s): $(tail -n 1 "$d/stderr" 2>/dev/null | head -c 300)"
            [ "$required" = true ] && failed_required=1
        fi
    fi
    M_SIZE="" M_PREC="" M_OUTDIR="" FB_PAT="" FB_CMD=()
    return 0
}

bench() {  # bench SIZE(HxW) PRECISION(f32|f16) REQUIRED
    local size="$1" prec="$2" imgsz
    imgsz="${size%x*},${size#*x}"
    [ "$size" = 640x640 ] && imgsz=640
    local envs=("${tv_env[@]}")
    # f16 runs on the gpu kernel table only: the default on a GPU, forced here so a software
    # Vulkan device (the dry run) runs the f16 rows too, unless --kernels chose a table
    if [ "$prec" = f16 ] && [ -z "$kernels" ]; then envs=(env TAPVISION_KERNELS=gpu); fi
    local cmd=("${envs[@]}" "$tv" bench --weights "$weights" --imgsz "$imgsz" --runs "$runs" --warmup "$warmup" --json -)
    M_SIZE="$size" M_PREC="$prec"
    if [ "$prec" = f32 ]; then  # f32 is what a binary without --precision runs
        FB_PAT="unexpected argument '--precision'"
        FB_CMD=("${cmd[@]}")
    fi
    run_step "tapvision-$size-$prec" bench "$3" 75 "${cmd[@]}" --precision "$prec"
}
ncnn_row() {  # ncnn_row SIZE fp16|fp32 REQUIRED
    M_SIZE="$1" M_PREC="$2"
    run_step "ncnn-vulkan-$1-$2" ncnn "$3" 90 "$py" "$helper" ncnn --bundle "$bundle" --size "$1" --mode "$2" \
        --runs "$runs" --warmup "$warmup" --lib "$ncnn_lib" --out @STEP@/result.json
}
torch_row() {  # torch_row SIZE fp32|fp16 REQUIRED
    M_SIZE="$1" M_PREC="$2"
    run_step "torch-$1-$2" torch "$3" 90 "$py" "$helper" torch --bundle "$bundle" --size "$1" --precision "$2" \
        --runs "$runs" --warmup "$warmup" --out @STEP@/result.json
}

log "bundle $bundle, runs $runs, warm-up $warmup, budget ${budget}s, Vulkan: $vk_setup"

# ---- machine and binary
run_step tapvision-version text true 15 "$tv" --version
if command -v nvidia-smi >/dev/null; then
    run_step nvidia-smi text false 20 sh -c 'nvidia-smi -L
        nvidia-smi --query-gpu=name,driver_version,memory.total,clocks.max.sm,power.limit,pstate --format=csv'
fi
run_step python-version text true 30 "$py" -c 'import sys, numpy, torch
print(sys.version.split()[0], "numpy", numpy.__version__, "torch", torch.__version__,
      "cuda", torch.version.cuda, "available", torch.cuda.is_available())'

# ---- ncnn from the bundled wheel for this Python, into a private folder (no registry)
ncnn_lib="$work/ncnn-lib"
pyver="$("$py" -c 'import sys; print(f"{sys.version_info[0]}{sys.version_info[1]}")' 2>/dev/null)"
wheel="$(ls "$bundle"/wheels/ncnn-*-cp"$pyver"-cp"$pyver"-*.whl 2>/dev/null | head -n 1)"
if [ -n "$wheel" ]; then
    run_step ncnn-install text false 60 sh -c '"$1" -m pip install --no-index --no-deps --no-compile -q --target "$2" "$3" \
        || "$1" -m zipfile -e "$3" "$2"; echo "$3"' sh "$py" "$ncnn_lib" "$wheel"
else
    ncnn_lib=""
    log "no bundled ncnn wheel for CPython $pyver: using an installed ncnn, if any"
fi

# ---- the targets' rows first (640x640), then the whole frame, then 384x640
bench 640x640 f32 true
bench 640x640 f16 true
ncnn_row 640x640 fp16 true
ncnn_row 640x640 fp32 true
torch_row 640x640 fp32 true
torch_row 640x640 fp16 true

mkdir -p "$work/images"
for f in "$bundle"/frames/*/color.png; do cp "$f" "$work/images/$(basename "$(dirname "$f")").png"; done
run_step detect detect true 90 "${tv_env[@]}" "$tv" detect --weights "$weights" --out "$work/detect" \
    --no-overlay "$work/images"
M_OUTDIR="$work/pose-geometry"  # the geometry alone, on detect's detections
run_step pose-geometry pose true 90 "${tv_env[@]}" "$tv" pose --frames "$bundle/frames" \
    --detections "$work/detect" --out "$work/pose-geometry"
M_OUTDIR="$work/pose-whole"  # the whole frame in one process: the network, then the geometry
run_step pose-whole pose true 120 "${tv_env[@]}" "$tv" pose --frames "$bundle/frames" \
    --weights "$weights" --out "$work/pose-whole"

bench 384x640 f32 true
bench 384x640 f16 true
ncnn_row 384x640 fp16 false
ncnn_row 384x640 fp32 false
torch_row 384x640 fp32 false
torch_row 384x640 fp16 false

# ---- one JSON
{
    printf '{"started_utc": %s, "elapsed_s": %s, "runs": %s, "warmup": %s, "quick": %s, "budget_s": %s, ' \
        "$(jstr "$started_utc")" "$SECONDS" "$runs" "$warmup" "$([ "$quick" = 1 ] && echo true || echo false)" "$budget"
    printf '"timeout_scale": %s, "python": %s, "tapvision_kernels": %s, "bundle": %s, "vulkan_setup": %s, ' \
        "$(jstr "$scale")" "$(jstr "$py")" "$([ -n "$kernels" ] && jstr "$kernels" || echo null)" \
        "$(jstr "$bundle")" "$(jstr "$vk_setup")"
    printf '"load_at_start": [%s]}\n' "$load_start"
} >"$work/settings.json"
timeout -k 5 60 "$py" "$helper" assemble --work "$work" --bundle "$bundle" --out "$out"
rc=$?
if { [ "$rc" = 0 ] || [ "$rc" = 1 ]; } && [ -s "$out" ]; then
    log "wrote $out ($(( SECONDS )) s in all)"
    "$py" - "$out" <<'EOF' 2>/dev/null || true
import json, sys
s = json.load(open(sys.argv[1]))["summary"]
print(json.dumps({k: s[k] for k in ("rubber_640x640_ms", "ratios_640x640", "whole_frame", "targets") if k in s}, indent=1))
EOF
    exit "$rc"
fi
log "assembling the JSON failed (exit $rc); writing the minimal one"
{
    printf '{"schema": "tapvision-gpu-check/1", "complete": false, "error": %s, "settings": ' \
        "$(jstr "gpu-check.py assemble exited $rc")"
    cat "$work/settings.json"
    printf ', "steps": ['
    sep=""
    for d in "$work"/steps/*/; do
        printf '%s{"step": %s, "exit_status": %s, "stderr_tail": %s}' "$sep" "$(jstr "$(basename "$d")")" \
            "$(cat "$d/rc" 2>/dev/null || echo null)" "$(jstr "$(tail -n 3 "$d/stderr" 2>/dev/null)")"
        sep=", "
    done
    printf ']}\n'
} >"$out"
exit 3
