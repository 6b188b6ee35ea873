#!/usr/bin/env bash
# Step 1 of the Docker smoke: apt-get install what the later steps need and this machine lacks:
# docker.io (a docker client; dockerd when no daemon answers; a client that builds with BuildKit)
# and debootstrap (only when the local base image has to be made and its tarball is not cached).
# Installs nothing when all are there.
#
# Exit status: 0 done; 77 skipped (something is missing and cannot be installed here); else failed.
# Environment: SHIFTNORM_DOCKER_BASE (a registry base: no debootstrap needed), DOCKER_HOST.
set -euo pipefail
# shellcheck source=scripts/docker/lib.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"

need=()
command -v docker >/dev/null 2>&1 || need+=(docker.io)
if ! command -v docker >/dev/null 2>&1 || ! daemon_answers; then
    command -v dockerd >/dev/null 2>&1 || need+=(docker.io)
fi
find_build_client || need+=(docker.io)
if [ -z "${SHIFTNORM_DOCKER_BASE:-}" ] && [ ! -s "$TARBALL" ]; then
    command -v debootstrap >/dev/null 2>&1 || need+=(debootstrap)
fi
if [ "${#need[@]}" -eq 0 ]; then
    note "(nothing to install; build client: $BUILD_DOCKER)"
    exit 0
fi

mapfile -t need < <(printf '%s\n' "${need[@]}" | sort -u)
[ "$(id -u)" = 0 ] || skip "needs ${need[*]} and is not root to apt-get install them"
command -v apt-get >/dev/null 2>&1 || skip "needs ${need[*]} and has no apt-get"
log "apt-get install ${need[*]}"
if ! { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
    --no-install-recommends "${need[@]}"; } >"$LOGS/apt.log" 2>&1; then
    show_log "$LOGS/apt.log" 20
    skip "apt-get install ${need[*]} failed (log: $LOGS/apt.log)"
fi
find_build_client || skip "no docker client that can build with BuildKit"
note "(installed ${need[*]}; build client: $BUILD_DOCKER)"
