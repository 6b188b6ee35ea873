#!/usr/bin/env bash
# Docker smoke test: build the image from ./Dockerfile (CPU variant), then run a tiny DrQ-v2 training
# in a container as the image's non-root user, with /work/data mounted from a host temp folder, and
# check on the host (tests/test_docker_smoke_outputs.py, through MlflowClient) that the MLflow store
# appeared there and holds a FINISHED run with an eval/episode_reward metric, the built commit as its
# git_commit tag, and its artifacts.
#
# The steps are the scripts in scripts/docker/, one job each, run in this order; each one's header
# says what it does:
#   install_tools.sh      apt-get install docker.io / debootstrap when missing
#   start_dockerd.sh      a daemon that answers: the existing one, or a private dockerd
#   build_base.sh         the local Debian bookworm base (debootstrap, docker import), cached
#   build_wheelhouse.sh   the wheelhouse from the host's pip (the host's CPU torch), cached
#   build_image.sh        docker build
#   check_image.sh        runs as non-root; `docker run IMAGE` prints the help
#   run_smoke.sh          the smoke training in a container, the host folder at /work/data
# then the host-side checks (pytest -m docker) and, on exit whatever happened, stop_dockerd.sh.
# Steps hand their results on through a state file (KEY=value lines, sourced here after each).
#
# Works without any registry. If no Docker daemon answers, a private dockerd is started (private
# socket, temporary data root, no bridge and no iptables changes) and stopped and removed at the end.
#
# Exit status: 0 passed; 77 skipped (no Docker daemon can be had here: one line says why); else failed.
# Arguments: further Hydra overrides for the smoke training.
#
# Environment:
#   SHIFTNORM_DOCKER_CACHE      cache dir: base rootfs tarball, wheelhouse, build context, logs
#                               (default /tmp/shiftnorm-docker)
#   SHIFTNORM_DOCKER_IMAGE      tag of the built image (default shiftnorm:smoke)
#   SHIFTNORM_DOCKER_BASE       use this base image instead of the debootstrap one (e.g.
#                               debian:bookworm-slim on a machine that reaches Docker Hub)
#   SHIFTNORM_DOCKER_WHEELS=0   no wheelhouse: pip in the build installs from the index
#   SHIFTNORM_DOCKER_DATA_ROOT  data root for a dockerd this script starts; kept afterwards, so the
#                               next run's build is cached (default: a temp dir, removed)
#   SHIFTNORM_DOCKER_TMPFS      auto (default): that temp data root is a tmpfs when 12 GiB of memory
#                               are available; 1: always; 0: never (on disk)
#   SHIFTNORM_DOCKER_KEEP=1     keep the host folder mounted at /work/data (its path is printed)
#   SHIFTNORM_DOCKER_THREADS    OMP_NUM_THREADS of the smoke training (default 1)
#   SHIFTNORM_PYTHON            host Python 3.11 with pip for the wheelhouse (default .venv/bin/python,
#                               else python3)
# The host-side checks run with .venv/bin/python (mlflow and pytest: `make install`).
set -euo pipefail

STEPS=$(cd "$(dirname "${BASH_SOURCE[0]}")/docker" && pwd)
# shellcheck source=scripts/docker/lib.sh
source "$STEPS/lib.sh"
CHECK_PY=$REPO/.venv/bin/python
CHECKS=tests/test_docker_smoke_outputs.py

now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }'; }
T_START=$(now)
PHASES=()
DATA=
SMOKE_CONTAINER=shiftnorm-smoke-$$
SMOKE_STATE=$(mktemp "${TMPDIR:-/tmp}/shiftnorm-smoke-state.XXXXXX")
export SMOKE_STATE SMOKE_CONTAINER

# One step: its script, timed, its results sourced from the state file. A step's non-zero exit
# status (77: skipped) ends this script with that status, through set -e and the EXIT trap.
phase() { # name, script, args...
    local name=$1 script=$2 t0 dt
    shift 2
    log "== $name"
    t0=$(now)
    state_set NOTE "" # (a step that writes no note must not show the previous step's)
    bash "$STEPS/$script" "$@"
    # shellcheck source=/dev/null
    source "$SMOKE_STATE"
    dt=$(since "$t0")
    PHASES+=("$(printf '%-22s %7ss' "$name" "$dt") $NOTE")
    log "   $name: ${dt}s $NOTE"
}

# shellcheck disable=SC2317,SC2329  # (invoked by the EXIT trap)
cleanup() {
    local rc=$? t0
    set +e
    t0=$(now)
    # shellcheck source=/dev/null
    source "$SMOKE_STATE" 2>/dev/null
    if [ -n "${DOCKER_OK:-}" ]; then
        docker rm -f "$SMOKE_CONTAINER" >/dev/null 2>&1
    fi
    bash "$STEPS/stop_dockerd.sh" "$SMOKE_STATE"
    if [ -n "$DATA" ] && [ -d "$DATA" ] && [ "${SHIFTNORM_DOCKER_KEEP:-0}" != 1 ]; then
        rm -rf "$DATA"
    fi
    rm -f "$SMOKE_STATE"
    if [ -n "${DAEMON_PID:-}" ]; then
        log "cleanup (daemon stopped, temporary folders removed): $(since "$t0")s; total $(since "$T_START")s"
    fi
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

phase "tools" install_tools.sh
phase "daemon" start_dockerd.sh
# A private daemon's socket (from the state file) for every docker call after this one.
if [ -n "${DOCKER_HOST:-}" ]; then export DOCKER_HOST; fi
DOCKER_OK=1
# A private daemon has no bridge: the build then uses the host's network (apt inside the build).
if [ -n "${DAEMON_PID:-}" ]; then export PRIVATE_DAEMON=1; fi
# Before the long build, and after the daemon so that "no daemon here" still exits 77: the host-side
# checks need the project's venv.
"$CHECK_PY" -c 'import mlflow, pytest' 2>/dev/null ||
    die "$CHECK_PY cannot import mlflow and pytest, which the host-side checks need (make install)"
phase "base image" build_base.sh
export BASE
phase "wheelhouse" build_wheelhouse.sh
phase "build" build_image.sh
phase "image checks" check_image.sh

DATA=$(mktemp -d "${TMPDIR:-/tmp}/shiftnorm-smoke-data.XXXXXX")
phase "smoke training" run_smoke.sh "$DATA" "$@"

log "== host checks"
t0=$(now)
(
    cd "$REPO"
    # No .pytest_cache nor bytecode: the checkout is not written to.
    SHIFTNORM_DOCKER_SMOKE_DIR=$DATA SHIFTNORM_DOCKER_SMOKE_UID=$IMAGE_UID \
        SHIFTNORM_DOCKER_SMOKE_COMMIT=$GIT_COMMIT PYTHONDONTWRITEBYTECODE=1 \
        "$CHECK_PY" -m pytest -m docker "$CHECKS" -q -rA -p no:cacheprovider
) || die "the MLflow store in $DATA does not pass the host-side checks ($CHECKS)"
PHASES+=("$(printf '%-22s %7ss' "host checks" "$(since "$t0")") (mounted folder: $(cd "$DATA" && ls -A | tr '\n' ' '))")

echo "docker-smoke: PASSED in $(since "$T_START")s; image $IMAGE ${IMAGE_SIZE_MB} MB"
printf '  %s\n' "${PHASES[@]}"
[ "${SHIFTNORM_DOCKER_KEEP:-0}" = 1 ] && log "kept the mounted folder: $DATA"
exit 0
