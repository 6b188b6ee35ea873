#!/usr/bin/env bash
# `make docker-gpu-build`: the CUDA variant of ./Dockerfile, built for real without a registry: on
# the Docker smoke's local Debian bookworm base (debootstrap), with exactly requirements/cuda.txt
# (PyPI's CUDA build of torch and its NVIDIA libraries as wheels, hashes checked), tagged
# $SHIFTNORM_DOCKER_IMAGE (default shiftnorm:cuda). Then, inside the image without a GPU: torch's
# CUDA and cuDNN versions, the installed versions against the lock, one frame rendered through EGL
# on the CPU (scripts/docker/check_gpu_image.sh), checked on the host by tests/test_docker_gpu_image.py.
# Prints the image's size and the build time (wheelhouse included). Downloads ~3 GB from PyPI: not in CI.
#
# Exit status: 0 passed; 77 skipped (no Docker daemon can be had here); else failed.
# Environment: as scripts/docker_smoke.sh (SHIFTNORM_DOCKER_CACHE, SHIFTNORM_DOCKER_DATA_ROOT, ...);
# SHIFTNORM_DOCKER_TMPFS defaults to 0 here (the image is ~10 GB: the daemon's data root on disk).
# With a GPU and NVIDIA's container toolkit the image then trains as the README's recipe 1:
#   docker run --rm --gpus all -v "$PWD/data:/work/data" shiftnorm:cuda agent=shiftnorm task=walker_walk preset=gpu
set -euo pipefail
export SHIFTNORM_DOCKER_IMAGE=${SHIFTNORM_DOCKER_IMAGE:-shiftnorm:cuda} SHIFTNORM_DOCKER_TMPFS=${SHIFTNORM_DOCKER_TMPFS:-0}
# the CUDA lock as a wheelhouse fetched by the host's pip (pip inside the build does not trust this
# network's TLS proxy), installed offline in the build as the Docker smoke installs the CPU lock
export VARIANT=cuda
STEPS=$(cd "$(dirname "${BASH_SOURCE[0]}")/docker" && pwd)
# shellcheck source=scripts/docker/lib.sh
source "$STEPS/lib.sh"
SMOKE_STATE=$(mktemp "${TMPDIR:-/tmp}/shiftnorm-gpu-build-state.XXXXXX")
export SMOKE_STATE
T_START=$(date +%s)
phase() { # name, script, args...
    local name=$1 script=$2 t0
    shift 2
    log "== $name"
    t0=$(date +%s)
    state_set NOTE ""
    bash "$STEPS/$script" "$@"
    # shellcheck source=/dev/null
    source "$SMOKE_STATE"
    log "   $name: $(($(date +%s) - t0))s $NOTE"
}
stop_daemon_at_exit

phase "tools" install_tools.sh
phase "daemon" start_dockerd.sh
if [ -n "${DOCKER_HOST:-}" ]; then export DOCKER_HOST; fi
if [ -n "${DAEMON_PID:-}" ]; then export PRIVATE_DAEMON=1; fi
phase "base image" build_base.sh
export BASE
t_build=$(date +%s)
phase "wheelhouse (cuda)" build_wheelhouse.sh
phase "build (cuda)" build_image.sh
build_s=$(($(date +%s) - t_build))
result=$LOGS/gpu-image.json
phase "image checks" check_gpu_image.sh "$result"
(
    cd "$REPO"
    SHIFTNORM_DOCKER_GPU_RESULT=$result PYTHONDONTWRITEBYTECODE=1 \
        .venv/bin/python -m pytest -m docker tests/test_docker_gpu_image.py -q -rA -p no:cacheprovider
) || die "the CUDA image does not pass tests/test_docker_gpu_image.py ($result)"
echo "docker-gpu-build: PASSED in $(($(date +%s) - T_START))s (build ${build_s}s); image $IMAGE ${IMAGE_SIZE_MB} MB"
echo "docker-gpu-build: $(cat "$result")"
