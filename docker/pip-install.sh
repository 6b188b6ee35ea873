#!/bin/sh
# Used by the Dockerfile's RUN steps: `pip install "$@"` into the image's venv.
#   /wheels (docker/wheels/ of the build context) holds *.whl: offline, from those wheels alone.
#   Otherwise from the package index, with TORCH_INDEX_URL as an extra index: "auto" means PyTorch's
#   CPU index for VARIANT=cpu (its torch 2.x.y+cpu sorts above PyPI's CUDA build) and none for
#   VARIANT=cuda (PyPI's torch is the CUDA build); "" means none; anything else is used as given.
# `--lock FILE`: exactly the versions of a hashed lock (requirements/*.txt). Online, pip checks every
#   hash; offline, the wheelhouse's downloads were checked against the lock when it was built
#   (scripts/docker/build_wheelhouse.sh) and wheels built there from sdists have hashes of their own,
#   so the versions are pinned and the hashes left out.
set -eu
if [ "${1:-}" = --lock ]; then
    lock=$2
    shift 2
    if ls /wheels/*.whl >/dev/null 2>&1; then
        grep -E '^[A-Za-z0-9].*==' "$lock" | sed 's/ .*//' > /tmp/pins.txt
        set -- -r /tmp/pins.txt "$@"
    else
        set -- --require-hashes -r "$lock" "$@"
    fi
fi
if ls /wheels/*.whl >/dev/null 2>&1; then
    exec pip install --no-cache-dir --no-index --find-links /wheels "$@"
fi
url=${TORCH_INDEX_URL-auto}
if [ "$url" = auto ]; then
    case "${VARIANT:-cpu}" in
        cpu) url=https://download.pytorch.org/whl/cpu ;;
        *) url= ;;
    esac
fi
exec pip install ${url:+--extra-index-url "$url"} "$@"
