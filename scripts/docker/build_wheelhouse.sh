#!/usr/bin/env bash
# Step 4 of the Docker smoke: a wheelhouse in $SHIFTNORM_DOCKER_CACHE/wheels for an offline image
# build (wheels-cuda for VARIANT=cuda, from requirements/cuda.txt): requirements/cpu.txt (the lock the Dockerfile installs; hashes checked on download) and the
# build backend of the project's install, fetched and built by the host's pip, which takes this
# machine's local CPU torch (pip inside the build cannot reach PyPI here).
# Reused while the requirements, the Python and pip are unchanged (a key file in the wheelhouse).
# SHIFTNORM_DOCKER_WHEELS=0: nothing to do (pip in the build installs from the index).
#
# Exit status: 0 done; else failed.
# Environment: SHIFTNORM_PYTHON (host Python 3.11 with pip; default .venv/bin/python, else python3).
set -euo pipefail
# shellcheck source=scripts/docker/lib.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"

if [ "${SHIFTNORM_DOCKER_WHEELS:-1}" = 0 ]; then
    note "(none: pip installs from the index)"
    exit 0
fi
PY=${SHIFTNORM_PYTHON:-}
if [ -z "$PY" ]; then
    if [ -x "$REPO/.venv/bin/python" ]; then PY=$REPO/.venv/bin/python; else PY=python3; fi
fi
"$PY" -c 'import sys; assert sys.version_info[:2] == (3, 11)' 2>/dev/null ||
    die "$PY is not Python 3.11, the image's Python (set SHIFTNORM_PYTHON)"
# the image's dependencies are the CPU lock (exact versions; pip checks each download's hash), plus
# the build backend of the project's own install
lock=$REPO/requirements/${VARIANT:-cpu}.txt  # VARIANT=cuda: PyPI's CUDA torch and its NVIDIA wheels
[ -f "$lock" ] || die "no $lock (make lock)"
key=$( (
    cat "$lock"
    "$PY" -VV
    "$PY" -m pip --version | cut -d' ' -f1-2
) | sha256sum | cut -c1-16)
if [ -f "$WHEELS/.key" ] && [ "$(cat "$WHEELS/.key")" = "$key" ]; then
    note "($(find "$WHEELS" -name '*.whl' | wc -l) wheels, cached)"
    exit 0
fi

rm -rf "$WHEELS.tmp"
log "pip wheel into $WHEELS ($PY)"
if ! { "$PY" -m pip wheel --quiet -w "$WHEELS.tmp" --require-hashes -r "$lock" &&
    "$PY" -m pip wheel --quiet -w "$WHEELS.tmp" "setuptools>=68" wheel; } >"$LOGS/wheels.log" 2>&1; then
    show_log "$LOGS/wheels.log" 30
    die "pip wheel failed (log: $LOGS/wheels.log)"
fi
torch_whl=$(cd "$WHEELS.tmp" && ls torch-*.whl 2>/dev/null | head -n 1)
case "${VARIANT:-cpu}:$torch_whl" in
    cpu:*+cpu* | cuda:torch-*) ;;
    cpu:*) die "the wheelhouse's torch is not a CPU build ('$torch_whl'): the host pip must find the local CPU wheel" ;;
esac
# The key goes in last and the folder is swapped in whole: a wheelhouse without its key (an
# interrupted build) is never taken for a cached one.
echo "$key" >"$WHEELS.tmp/.key"
rm -rf "$WHEELS"
mv "$WHEELS.tmp" "$WHEELS"
note "($(find "$WHEELS" -name '*.whl' | wc -l) wheels, $(du -sh "$WHEELS" | cut -f1), $torch_whl)"
