# Sourced by the training-data scripts (styles-training-data.sh, held-out-family-data.sh): the engine
# binary and Python they run, and a wait that fails when a background job failed.
#
#   TAPVISION  engine binary (default target/release/tapvision)
#   PYTHON     Python with the companion's needs (default .venv/bin/python); a path is made
#              absolute, a bare command name (python3) is kept as it is
T=$(realpath "${TAPVISION:-./target/release/tapvision}")
PY=${PYTHON:-.venv/bin/python}
case $PY in */*) PY=$(realpath -s "$PY") ;; esac

# Wait for every background job of the calling shell; return the last failure's status (a bare
# `wait` returns 0 whatever the jobs returned).
wait_all() {
    local rc=0 j
    for j in $(jobs -p); do wait "$j" || rc=$?; done
    return "$rc"
}
