# Sourced by the scripts in scripts/docker/ (not run on its own): the settings they share, their
# messages, and the state file through which each step hands its results to the next.
#
# Exit status of every step: 0 done; 77 skipped (no Docker daemon can be had here: one line says
# why); else failed. scripts/docker_smoke.sh passes the first non-zero one on as its own.
#
# Environment (read by the steps that need it; see scripts/docker_smoke.sh for the whole list):
#   SHIFTNORM_DOCKER_CACHE   cache dir: base rootfs tarball, wheelhouse, build context, logs
#                            (default /tmp/shiftnorm-docker)
#   SHIFTNORM_DOCKER_IMAGE   tag of the built image (default shiftnorm:smoke)
#   SMOKE_STATE              file the steps append KEY=value lines to (shell-quoted) and the
#                            orchestrator sources after each step; unset: results are only logged
# shellcheck shell=bash disable=SC2034  # (the variables set here are used by the steps)
# The steps set it too; here as well, so that nothing sourcing this runs without it.
set -euo pipefail

SKIP=77
REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
CACHE=${SHIFTNORM_DOCKER_CACHE:-/tmp/shiftnorm-docker}
IMAGE=${SHIFTNORM_DOCKER_IMAGE:-shiftnorm:smoke}
LOCAL_BASE=local/shiftnorm-bookworm-minbase
SUITE=bookworm
TARBALL=$CACHE/$SUITE-minbase.tar
WHEELS=$CACHE/wheels$([ "${VARIANT:-cpu}" = cpu ] || echo "-${VARIANT}")  # one wheelhouse per image variant
LOGS=$CACHE/logs
mkdir -p "$CACHE" "$LOGS"

log() { echo "docker-smoke: $*"; }
die() {
    echo "docker-smoke: FAILED: $*" >&2
    exit 1
}
skip() {
    echo "docker-smoke: SKIPPED: $*"
    exit "$SKIP"
}
show_log() { # file, lines
    echo "----- last ${2:-60} lines of $1 -----" >&2
    tail -n "${2:-60}" "$1" >&2 || true
    echo "-----" >&2
}

# Hand a result to the later steps (and to the orchestrator's summary): KEY=value, quoted so that
# sourcing the file gives back the value as it was.
state_set() { # key, value
    [ -n "${SMOKE_STATE:-}" ] || return 0
    printf '%s=%q\n' "$1" "$2" >>"$SMOKE_STATE"
}
# The detail shown next to the current step's time in the summary.
note() { state_set NOTE "$*"; }

# Whether process $1 is still running. Not `kill -0` alone: a dockerd started by start_dockerd.sh
# outlives that script, and once it exits it may stay a zombie (alive for kill -0) when the process
# it was reparented to does not reap children.
alive() { # pid
    local st
    st=$(sed 's/^.*) //' "/proc/$1/stat" 2>/dev/null) || return 1
    [ -n "$st" ] && [ "${st%% *}" != Z ]
}

daemon_answers() { timeout 20 docker info >/dev/null 2>&1; }

# A docker client that can build with BuildKit (RUN --mount): one with buildx, or a pre-23 client
# (Debian's docker.io 20.10 at /usr/bin/docker) with DOCKER_BUILDKIT=1. A 23+ client without buildx
# refuses DOCKER_BUILDKIT=1 and its legacy builder rejects --mount. Sets BUILD_DOCKER.
find_build_client() {
    BUILD_DOCKER=
    local c v
    for c in docker /usr/bin/docker; do
        command -v "$c" >/dev/null 2>&1 || continue
        if "$c" buildx version >/dev/null 2>&1; then
            BUILD_DOCKER=$(command -v "$c")
            return 0
        fi
        v=$("$c" --version 2>/dev/null | sed -n 's/^Docker version \([0-9][0-9]*\)\..*/\1/p')
        if [ -n "$v" ] && [ "$v" -lt 23 ] 2>/dev/null; then
            BUILD_DOCKER=$(command -v "$c")
            return 0
        fi
    done
    return 1
}

# The uid and gid the image runs as (its USER; a bare uid means gid = uid). Sets IMAGE_UID, IMAGE_GID.
image_user() {
    local user
    user=$(docker image inspect -f '{{.Config.User}}' "$IMAGE")
    IMAGE_UID=${user%%:*}
    IMAGE_GID=${user#*:}
    [ "$IMAGE_GID" != "$user" ] || IMAGE_GID=$IMAGE_UID
    case "$IMAGE_UID" in '' | 0 | root) die "the image's user is '$user', not a non-root uid" ;; esac
}

# The EXIT/INT/TERM traps of an orchestrator that only needs its daemon stopped and its state file
# removed at the end, however it ends (docker_gpu_build.sh, fresh_machine_check.sh).
stop_daemon_at_exit() {
    # shellcheck disable=SC2154  # (rc is set inside the trap)
    trap 'rc=$?; set +e; bash "$REPO/scripts/docker/stop_dockerd.sh" "$SMOKE_STATE"; rm -f "$SMOKE_STATE"; exit "$rc"' EXIT
    trap 'exit 130' INT
    trap 'exit 143' TERM
}
