# Sourced by the scripts that wrap a Python helper (bench-peers.sh, gpu-bundle.sh): sets `here`
# and `repo`, picks the Python as every script does ($PYTHON, else the repo's virtual environment
# ${TAPVISION_VENV:-.venv}, else python3) into `py`, and sets `has_tapvision=1` when the
# arguments already name a binary with --tapvision.
here="$(cd "$(dirname "${BASH_SOURCE[1]}")" && pwd)"
repo="$(dirname "$here")"
venv="${TAPVISION_VENV:-.venv}"
case "$venv" in /*) ;; *) venv="$repo/$venv" ;; esac
if [ -n "${PYTHON:-}" ]; then
    py="$PYTHON"
elif [ -x "$venv/bin/python" ]; then
    py="$venv/bin/python"
else
    py=python3
fi
has_tapvision=0
for a in "$@"; do
    case "$a" in --tapvision|--tapvision=*) has_tapvision=1 ;; esac
done
