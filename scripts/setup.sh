#!/usr/bin/env bash
# Installs what tapvision's commands and tests need on a fresh Debian machine:
#  - a Vulkan driver: Mesa lavapipe (software Vulkan) when no Vulkan ICD is installed;
#  - the Rust toolchain is assumed (rustup's cargo);
#  - with --python: a virtual environment in .venv with the training companion (python/)
#    and the reference tools (torch, ultralytics) used by the parity tests and fixtures, every
#    package at its version in python/constraints.txt (a .venv that differs is repaired).
set -euo pipefail
cd "$(dirname "$0")/.."

as_root() { if [ "$(id -u)" = 0 ]; then "$@"; else sudo "$@"; fi; }

if ! ls /usr/share/vulkan/icd.d/*.json >/dev/null 2>&1 && ! ls /etc/vulkan/icd.d/*.json >/dev/null 2>&1; then
    echo "setup: no Vulkan driver found; installing Mesa lavapipe (mesa-vulkan-drivers)"
    as_root apt-get update -qq
    DEBIAN_FRONTEND=noninteractive as_root apt-get install -y -qq mesa-vulkan-drivers libvulkan1 >/dev/null
fi

if [ "${1:-}" = "--python" ]; then
    VENV="${TAPVISION_VENV:-.venv}"
    CONSTRAINTS=python/constraints.txt
    pin() { sed -n "s/^$1==//p" "$CONSTRAINTS"; }
    created=0
    if [ ! -x "$VENV/bin/python" ]; then
        echo "setup: creating the Python environment in $VENV (torch + ultralytics: a few minutes the first time)"
        python3 -m venv "$VENV"
        created=1
    fi
    if ! differences=$("$VENV/bin/python" scripts/check-venv.py); then
        if [ "$created" = 0 ]; then
            echo "setup: $VENV differs from $CONSTRAINTS; repairing:"
            echo "$differences" | sed 's/^/setup:   /'
        fi
        pip_install() { "$VENV/bin/pip" install -q --no-cache-dir --no-warn-conflicts -c "$CONSTRAINTS" "$@"; }
        pip_install "pip==$(pin pip)" "packaging==$(pin packaging)"
        avail_gb=$(df -Pk "$VENV" | awk 'NR==2 {print int($4 / 1048576)}')
        if [ "$avail_gb" -lt 6 ]; then
            echo "setup: warning: ${avail_gb} GB free where $VENV lives; torch and its CUDA libraries need about 5 GB" \
                "(TAPVISION_VENV=<folder> puts the environment on another disk)" >&2
        fi
        # PyPI's Linux torch wheel pulls ~3.5 GB of CUDA wheels. Installed in one pip command, all of
        # them sit on disk (downloaded) beside their unpacked copies, ~10 GB at the peak. So pip first
        # resolves the closure of the companion and its test tools at the pins without installing
        # anything, and then each package of it that is not yet at its pin is installed alone,
        # without its requirements (they are in the closure) and without pip's cache: the peak stays
        # near the installed size. Triton (1 GB), a requirement of torch, is left out: it is the
        # compiler behind torch.compile on CUDA devices, and nothing here compiles or runs on CUDA
        # (a GPU machine trains with its own PyTorch, docs/training-on-a-gpu.md). Pinned packages
        # installed at other versions (say ncnn, beyond the tests' needs) go back to their pins too.
        report="$VENV/closure.json"
        "$VENV/bin/pip" install -q --no-cache-dir --dry-run --ignore-installed -c "$CONSTRAINTS" \
            --report "$report" -e "./python[test]"
        "$VENV/bin/python" scripts/check-venv.py --to-install "$report" |
            while read -r pinned; do pip_install --no-deps "$pinned"; done
        rm -f "$report"
        pip_install --no-deps -e "./python[test]"
        if ! differences=$("$VENV/bin/python" scripts/check-venv.py); then
            echo "setup: $VENV still differs from $CONSTRAINTS after installing:" >&2
            echo "$differences" | sed 's/^/setup:   /' >&2
            exit 1
        fi
    fi
fi
