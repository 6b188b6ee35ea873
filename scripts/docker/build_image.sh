#!/usr/bin/env bash
# Step 5 of the Docker smoke: docker build of ./Dockerfile ($VARIANT, default cpu) on $BASE, tagged
# $SHIFTNORM_DOCKER_IMAGE, from a copy of the files the image takes (see .dockerignore) with the
# wheelhouse hard-linked into docker/wheels/: the checkout itself is never written to. The image is
# labelled with the checkout's HEAD (GIT_COMMIT), which MLflow's git_commit tag then carries.
#
# Writes GIT_COMMIT and IMAGE_SIZE_MB to $SMOKE_STATE.
# Exit status: 0 built; else failed.
# Environment: BASE (required: the base image, from build_base.sh), PRIVATE_DAEMON=1 when the daemon
# is one start_dockerd.sh started (it has no bridge: builds use the host's network for apt),
# SHIFTNORM_DOCKER_WHEELS=0 (no wheelhouse).
set -euo pipefail
# shellcheck source=scripts/docker/lib.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
[ -n "${BASE:-}" ] || die "BASE (the base image) is not set"
find_build_client || die "no docker client that can build with BuildKit (install_tools.sh installs one)"

CTX=$CACHE/context
rm -rf "$CTX"
mkdir -p "$CTX"
for f in Dockerfile .dockerignore pyproject.toml setup.py MANIFEST.in README.md conf requirements src docker; do
    cp -a "$REPO/$f" "$CTX/"
done
find "$CTX/docker/wheels" -mindepth 1 ! -name .gitignore -exec rm -rf {} +
if [ "${SHIFTNORM_DOCKER_WHEELS:-1}" != 0 ]; then
    cp -al "$WHEELS"/*.whl "$CTX/docker/wheels/" 2>/dev/null || cp -a "$WHEELS"/*.whl "$CTX/docker/wheels/"
fi
# VARIANT=cuda (scripts/docker_gpu_build.sh): the CUDA variant on the same local base, PyPI's CUDA torch
VARIANT=${VARIANT:-cpu}
build_args=(--build-arg "VARIANT=$VARIANT" --build-arg "CPU_BASE_IMAGE=$BASE" --build-arg "CUDA_BASE_IMAGE=$BASE")
[ "${SHIFTNORM_DOCKER_WHEELS:-1}" != 0 ] && build_args+=(--build-arg TORCH_INDEX_URL=)
commit=$(git -C "$REPO" rev-parse HEAD 2>/dev/null || echo unknown)
state_set GIT_COMMIT "$commit"
build_args+=(--build-arg "GIT_COMMIT=$commit")
build_net=()
[ "${PRIVATE_DAEMON:-0}" = 1 ] && build_net=(--network host)
if ! DOCKER_BUILDKIT=1 "$BUILD_DOCKER" build --progress=plain "${build_net[@]}" "${build_args[@]}" \
    -t "$IMAGE" "$CTX" >"$LOGS/build.log" 2>&1; then
    show_log "$LOGS/build.log" 60
    die "docker build failed (log: $LOGS/build.log)"
fi
size=$(docker image inspect -f '{{.Size}}' "$IMAGE")
size_mb=$((size / 1000000))
state_set IMAGE_SIZE_MB "$size_mb"
cached=$(grep -c ' CACHED$' "$LOGS/build.log" || true)
note "($IMAGE, ${size_mb} MB, $cached steps cached, built with $BUILD_DOCKER)"
