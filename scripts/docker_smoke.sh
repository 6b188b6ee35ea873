#!/usr/bin/env bash
# Docker smoke test: build the image from ./Dockerfile (CPU variant), then run a tiny DrQ-v2 training
# in a container as the image's non-root user, with /work/data mounted from a host temp folder, and
# check on the host that the MLflow store appeared there and holds a FINISHED run with an
# eval/episode_reward metric.
#
# Works without any registry: the base image is a local Debian bookworm (debootstrap --variant=minbase,
# then docker import) and Python packages come from a wheelhouse built on the host with pip (so the
# host's CPU torch is used), bind-mounted into the build. If no Docker daemon answers, it starts its
# own dockerd (private socket, temporary data root, no bridge and no iptables changes) and stops and
# removes it at the end. docker.io and debootstrap are apt-installed when missing.
#
# Exit status: 0 passed; 77 skipped (no Docker daemon can be had here: one line says why); else failed.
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
set -euo pipefail

SKIP=77
REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
CACHE=${SHIFTNORM_DOCKER_CACHE:-/tmp/shiftnorm-docker}
IMAGE=${SHIFTNORM_DOCKER_IMAGE:-shiftnorm:smoke}
LOCAL_BASE=local/shiftnorm-bookworm-minbase
SUITE=bookworm
LOGS=$CACHE/logs
CONTAINER=shiftnorm-smoke-$$

# The smoke training: the quick preset cut to 800 frames (100 env steps of cartpole_swingup, the
# last 50 with an update every 2), tiny MLPs, one evaluation episode (at frame 0). Arguments given
# to this script are appended as further Hydra overrides.
TRAIN_ARGS=(
    preset=quick task.num_train_frames=800 agent.loop.num_seed_frames=400 agent.replay.batch_size=8
    agent.replay.capacity=5000 agent.model.hidden_dim=32 agent.model.feature_dim=16
    agent.model.num_expl_steps=50 eval_every_frames=100000 num_eval_episodes=1 "$@"
)

T_START=$(date +%s.%N)
PHASES=()
DAEMON_PID=
DAEMON_ROOT=
EXEC_ROOT=
REMOVE_DAEMON_ROOT=0
TMPFS_ROOT=0
DATA=

log() { echo "docker-smoke: $*"; }
die() {
    echo "docker-smoke: FAILED: $*" >&2
    exit 1
}
skip() {
    echo "docker-smoke: SKIPPED: $*"
    exit "$SKIP"
}
now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }'; }
phase_start() {
    PHASE_NAME=$1
    PHASE_T0=$(now)
    log "== $PHASE_NAME"
}
phase_end() {
    local dt
    dt=$(since "$PHASE_T0")
    PHASES+=("$(printf '%-22s %7ss' "$PHASE_NAME" "$dt") ${1:-}")
    log "   $PHASE_NAME: ${dt}s ${1:-}"
}
show_log() { # file, lines
    echo "----- last ${2:-60} lines of $1 -----" >&2
    tail -n "${2:-60}" "$1" >&2 || true
    echo "-----" >&2
}

# shellcheck disable=SC2317  # (invoked by the EXIT trap)
cleanup() {
    local rc=$? t0
    set +e
    t0=$(now)
    if [ -n "${DOCKER_HOST_OK:-}" ]; then
        docker rm -f "$CONTAINER" >/dev/null 2>&1
    fi
    if [ -n "$DAEMON_PID" ] && kill -0 "$DAEMON_PID" 2>/dev/null; then
        log "stopping the dockerd this script started (pid $DAEMON_PID)"
        kill -TERM "$DAEMON_PID"
        for _ in $(seq 60); do
            kill -0 "$DAEMON_PID" 2>/dev/null || break
            sleep 0.5
        done
        if kill -0 "$DAEMON_PID" 2>/dev/null; then
            log "dockerd did not stop in 30 s: SIGKILL"
            kill -KILL "$DAEMON_PID"
            sleep 1
        fi
        wait "$DAEMON_PID" 2>/dev/null
    fi
    if [ -n "$EXEC_ROOT" ] && [ -d "$EXEC_ROOT" ]; then
        awk -v r="$EXEC_ROOT/" 'index($2, r) == 1 { print $2 }' /proc/self/mounts | sort -r |
            while read -r m; do umount -l "$m"; done
        rm -rf "$EXEC_ROOT"
    fi
    if [ "$REMOVE_DAEMON_ROOT" = 1 ] && [ -n "$DAEMON_ROOT" ] && [ -d "$DAEMON_ROOT" ]; then
        # Anything dockerd left mounted below its root (it unmounts on a clean stop).
        awk -v r="$DAEMON_ROOT/" 'index($2, r) == 1 { print $2 }' /proc/self/mounts | sort -r |
            while read -r m; do umount -l "$m"; done
        if [ "$TMPFS_ROOT" = 1 ]; then
            umount "$DAEMON_ROOT" || umount -l "$DAEMON_ROOT"
            rmdir "$DAEMON_ROOT"
        else
            rm -rf "$DAEMON_ROOT"
        fi
    fi
    if [ -n "$DATA" ] && [ -d "$DATA" ] && [ "${SHIFTNORM_DOCKER_KEEP:-0}" != 1 ]; then
        rm -rf "$DATA"
    fi
    if [ -n "$DAEMON_PID" ]; then
        log "cleanup (daemon stopped, temporary folders removed): $(since "$t0")s; total $(since "$T_START")s"
    fi
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

mkdir -p "$CACHE" "$LOGS"

# ---------------------------------------------------------------------------------------------
# Tools and daemon
# ---------------------------------------------------------------------------------------------
phase_start "daemon"

daemon_answers() { timeout 20 docker info >/dev/null 2>&1; }

# A docker client that can build with BuildKit (RUN --mount): one with buildx, or a pre-23 client
# (Debian's docker.io 20.10 at /usr/bin/docker) with DOCKER_BUILDKIT=1. A 23+ client without buildx
# refuses DOCKER_BUILDKIT=1 and its legacy builder rejects --mount.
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

need=()
command -v docker >/dev/null 2>&1 || need+=(docker.io)
if ! command -v docker >/dev/null 2>&1 || ! daemon_answers; then
    command -v dockerd >/dev/null 2>&1 || need+=(docker.io)
fi
find_build_client || need+=(docker.io)
if [ -z "${SHIFTNORM_DOCKER_BASE:-}" ] && [ ! -s "$CACHE/$SUITE-minbase.tar" ]; then
    command -v debootstrap >/dev/null 2>&1 || need+=(debootstrap)
fi
if [ "${#need[@]}" -gt 0 ]; then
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
fi

if daemon_answers; then
    log "using the Docker daemon that answers at ${DOCKER_HOST:-the default socket}"
else
    [ "$(id -u)" = 0 ] || skip "no Docker daemon answers and starting dockerd needs root"
    command -v dockerd >/dev/null 2>&1 || skip "no Docker daemon answers and there is no dockerd"
    if [ -n "${SHIFTNORM_DOCKER_DATA_ROOT:-}" ]; then
        DAEMON_ROOT=$SHIFTNORM_DOCKER_DATA_ROOT
        mkdir -p "$DAEMON_ROOT"
    else
        DAEMON_ROOT=$(mktemp -d "${TMPDIR:-/tmp}/shiftnorm-dockerd.XXXXXX")
        REMOVE_DAEMON_ROOT=1
        # On tmpfs where memory allows (it needs ~6 GB): faster layers, and removing ~5 GB of
        # small files from disk afterwards takes minutes on this machine, unmounting no time.
        avail_kb=$(awk '/^MemAvailable:/ { print $2 }' /proc/meminfo)
        case "${SHIFTNORM_DOCKER_TMPFS:-auto}" in
            0) ;;
            1) TMPFS_ROOT=1 ;;
            *) [ "${avail_kb:-0}" -ge $((12 * 1024 * 1024)) ] && TMPFS_ROOT=1 ;;
        esac
        if [ "$TMPFS_ROOT" = 1 ] &&
            ! mount -t tmpfs -o "size=$((${avail_kb:-0} * 3 / 4))k,mode=0711" shiftnorm-dockerd "$DAEMON_ROOT"; then
            TMPFS_ROOT=0
        fi
    fi
    # The exec root (sockets, runtime state) stays short and temporary even for a kept data root.
    EXEC_ROOT=$(mktemp -d /tmp/snd-exec.XXXXXX)
    mkdir -p "$DAEMON_ROOT/data"
    export DOCKER_HOST="unix://$EXEC_ROOT/docker.sock"
    dockerd --data-root "$DAEMON_ROOT/data" --exec-root "$EXEC_ROOT/exec" \
        --pidfile "$EXEC_ROOT/dockerd.pid" --host "$DOCKER_HOST" \
        --bridge none --iptables=false --ip-masq=false >"$LOGS/dockerd.log" 2>&1 &
    DAEMON_PID=$!
    for _ in $(seq 120); do
        daemon_answers && break
        kill -0 "$DAEMON_PID" 2>/dev/null || break
        sleep 0.5
    done
    if ! daemon_answers; then
        show_log "$LOGS/dockerd.log" 20
        skip "could not start dockerd (log: $LOGS/dockerd.log)"
    fi
    log "started dockerd pid $DAEMON_PID, data root $DAEMON_ROOT/data$([ "$TMPFS_ROOT" = 1 ] && echo ' (tmpfs)'), $DOCKER_HOST"
fi
DOCKER_HOST_OK=1
BUILD_NET=()
# A daemon started here has no bridge: builds use the host's network (apt inside the build).
[ -n "$DAEMON_PID" ] && BUILD_NET=(--network host)
phase_end "(build client: $BUILD_DOCKER)"

# ---------------------------------------------------------------------------------------------
# Base image
# ---------------------------------------------------------------------------------------------
phase_start "base image"
if [ -n "${SHIFTNORM_DOCKER_BASE:-}" ]; then
    BASE=$SHIFTNORM_DOCKER_BASE
    phase_end "($BASE, from its registry)"
elif docker image inspect "$LOCAL_BASE" >/dev/null 2>&1; then
    BASE=$LOCAL_BASE
    phase_end "($BASE, already in the daemon)"
else
    BASE=$LOCAL_BASE
    TARBALL=$CACHE/$SUITE-minbase.tar
    how="imported from $TARBALL"
    if [ ! -s "$TARBALL" ]; then
        # The machine's own Debian mirror: the first URI serving $SUITE in its apt sources.
        mirror=$(cat /etc/apt/sources.list.d/*.sources 2>/dev/null | awk -v s="$SUITE" '
            /^[ \t]*$/ { if (uri != "" && hit) { print uri; exit } uri = ""; hit = 0; next }
            /^URIs:/ { uri = $2 }
            /^Suites:/ { for (i = 2; i <= NF; i++) if ($i == s) hit = 1 }
            END { if (uri != "" && hit) print uri }' | head -n 1)
        if [ -z "$mirror" ] && [ -f /etc/apt/sources.list ]; then
            mirror=$(awk -v s="$SUITE" '$1 == "deb" && $3 == s { print $2; exit }' /etc/apt/sources.list)
        fi
        mirror=${mirror:-http://deb.debian.org/debian}
        ROOTFS=$CACHE/rootfs.tmp
        rm -rf "$ROOTFS" "$TARBALL.tmp"
        log "debootstrap --variant=minbase $SUITE from $mirror"
        if ! debootstrap --variant=minbase "$SUITE" "$ROOTFS" "$mirror" >"$LOGS/debootstrap.log" 2>&1; then
            show_log "$LOGS/debootstrap.log" 30
            die "debootstrap failed (log: $LOGS/debootstrap.log)"
        fi
        # apt inside the build uses this machine's sources and settings (e.g. a snapshot mirror's
        # Check-Valid-Until off).
        rm -f "$ROOTFS/etc/apt/sources.list"
        for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list /etc/apt/sources.list.d/*.sources; do
            [ -f "$f" ] && cp "$f" "$ROOTFS$f"
        done
        for f in /etc/apt/apt.conf.d/*; do
            [ -f "$f" ] && grep -qi -e 'Check-Valid-Until' -e 'Check-Date' "$f" && cp "$f" "$ROOTFS$f"
        done
        rm -rf "$ROOTFS"/var/cache/apt/archives/*.deb "$ROOTFS"/var/lib/apt/lists/* \
            "$ROOTFS"/var/cache/apt/*.bin "$ROOTFS"/var/log/*.log
        tar -C "$ROOTFS" --numeric-owner -cf "$TARBALL.tmp" .
        mv "$TARBALL.tmp" "$TARBALL"
        rm -rf "$ROOTFS"
        how="debootstrap from $mirror, imported"
    fi
    # An imported image has no environment at all: give it Debian's PATH.
    docker import \
        --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
        "$TARBALL" "$LOCAL_BASE" >/dev/null
    phase_end "($BASE, $how)"
fi

# ---------------------------------------------------------------------------------------------
# Wheelhouse
# ---------------------------------------------------------------------------------------------
phase_start "wheelhouse"
WHEELS=$CACHE/wheels
if [ "${SHIFTNORM_DOCKER_WHEELS:-1}" = 0 ]; then
    phase_end "(none: pip installs from the index)"
else
    PY=${SHIFTNORM_PYTHON:-}
    if [ -z "$PY" ]; then
        if [ -x "$REPO/.venv/bin/python" ]; then PY=$REPO/.venv/bin/python; else PY=python3; fi
    fi
    "$PY" -c 'import sys; assert sys.version_info[:2] == (3, 11)' 2>/dev/null ||
        die "$PY is not Python 3.11, the image's Python (set SHIFTNORM_PYTHON)"
    # The project's [project] dependencies (what the Dockerfile installs) and the build backend
    # for its editable install; resolved by the host's pip, which takes the machine's CPU torch.
    "$PY" -c 'import sys, tomllib
deps = tomllib.load(open(sys.argv[1], "rb"))["project"]["dependencies"]
print("\n".join(deps + ["setuptools>=68", "wheel"]))' "$REPO/pyproject.toml" >"$CACHE/requirements.txt"
    key=$( (
        cat "$CACHE/requirements.txt"
        "$PY" -VV
        "$PY" -m pip --version | cut -d' ' -f1-2
    ) | sha256sum | cut -c1-16)
    if [ -f "$WHEELS/.key" ] && [ "$(cat "$WHEELS/.key")" = "$key" ]; then
        phase_end "($(find "$WHEELS" -name '*.whl' | wc -l) wheels, cached)"
    else
        rm -rf "$WHEELS.tmp"
        log "pip wheel into $WHEELS ($PY)"
        if ! "$PY" -m pip wheel --quiet -w "$WHEELS.tmp" -r "$CACHE/requirements.txt" >"$LOGS/wheels.log" 2>&1; then
            show_log "$LOGS/wheels.log" 30
            die "pip wheel failed (log: $LOGS/wheels.log)"
        fi
        torch_whl=$(cd "$WHEELS.tmp" && ls torch-*.whl 2>/dev/null | head -n 1)
        case "$torch_whl" in
            *+cpu*) ;;
            *) die "the wheelhouse's torch is not a CPU build ('$torch_whl'): the host pip must find the local CPU wheel" ;;
        esac
        echo "$key" >"$WHEELS.tmp/.key"
        rm -rf "$WHEELS"
        mv "$WHEELS.tmp" "$WHEELS"
        phase_end "($(find "$WHEELS" -name '*.whl' | wc -l) wheels, $(du -sh "$WHEELS" | cut -f1), $torch_whl)"
    fi
fi

# ---------------------------------------------------------------------------------------------
# Build
# ---------------------------------------------------------------------------------------------
phase_start "build"
# The build context: the files the image takes (see .dockerignore), with the wheelhouse in
# docker/wheels/ (hard links). A copy, so the checkout itself is never written to.
CTX=$CACHE/context
rm -rf "$CTX"
mkdir -p "$CTX"
for f in Dockerfile .dockerignore pyproject.toml README.md conf src docker; do
    cp -a "$REPO/$f" "$CTX/"
done
find "$CTX/docker/wheels" -mindepth 1 ! -name .gitignore -exec rm -rf {} +
if [ "${SHIFTNORM_DOCKER_WHEELS:-1}" != 0 ]; then
    cp -al "$WHEELS"/*.whl "$CTX/docker/wheels/" 2>/dev/null || cp -a "$WHEELS"/*.whl "$CTX/docker/wheels/"
fi
build_args=(--build-arg "CPU_BASE_IMAGE=$BASE")
[ "${SHIFTNORM_DOCKER_WHEELS:-1}" != 0 ] && build_args+=(--build-arg TORCH_INDEX_URL=)
commit=$(git -C "$REPO" rev-parse HEAD 2>/dev/null || echo unknown)
build_args+=(--build-arg "GIT_COMMIT=$commit")
if ! DOCKER_BUILDKIT=1 "$BUILD_DOCKER" build --progress=plain "${BUILD_NET[@]}" "${build_args[@]}" \
    -t "$IMAGE" "$CTX" >"$LOGS/build.log" 2>&1; then
    show_log "$LOGS/build.log" 60
    die "docker build failed (log: $LOGS/build.log)"
fi
size=$(docker image inspect -f '{{.Size}}' "$IMAGE")
size_mb=$((size / 1000000))
cached=$(grep -c ' CACHED$' "$LOGS/build.log" || true)
phase_end "($IMAGE, ${size_mb} MB, $cached steps cached)"

# ---------------------------------------------------------------------------------------------
# Run
# ---------------------------------------------------------------------------------------------
phase_start "image checks"
user=$(docker image inspect -f '{{.Config.User}}' "$IMAGE")
uid=${user%%:*}
gid=${user#*:}
[ "$gid" != "$user" ] || gid=$uid
case "$uid" in '' | 0 | root) die "the image's user is '$user', not a non-root uid" ;; esac
[ "$(docker run --rm --network none "$IMAGE" id -u)" = "$uid" ] || die "the container does not run as uid $uid"
docker run --rm --network none "$IMAGE" >"$LOGS/help.log" 2>&1 || {
    show_log "$LOGS/help.log" 30
    die "'docker run $IMAGE' (its help) failed"
}
grep -q 'preset: quick' "$LOGS/help.log" || {
    show_log "$LOGS/help.log" 30
    die "'docker run $IMAGE' did not print shiftnorm-train's help"
}
phase_end "(runs as uid $uid; 'docker run $IMAGE' prints the help)"

phase_start "smoke training"
DATA=$(mktemp -d "${TMPDIR:-/tmp}/shiftnorm-smoke-data.XXXXXX")
chown "$uid:$gid" "$DATA"
log "docker run --network none -v $DATA:/work/data $IMAGE shiftnorm-train ${TRAIN_ARGS[*]}"
# One OpenMP thread: on a 2-core machine that other jobs also load, torch's default of one thread
# per core spins and slows a run like this one 2-3 times (83 s against 207 s measured here).
if ! timeout 600 docker run --name "$CONTAINER" --rm --network none -v "$DATA:/work/data" \
    -e "OMP_NUM_THREADS=${SHIFTNORM_DOCKER_THREADS:-1}" \
    "$IMAGE" shiftnorm-train "${TRAIN_ARGS[@]}" >"$LOGS/train.log" 2>&1; then
    show_log "$LOGS/train.log" 60
    die "the smoke training failed in the container (log: $LOGS/train.log)"
fi
phase_end

phase_start "host checks"
[ -f "$DATA/mlflow.db" ] || die "no mlflow.db in the mounted folder $DATA: $(ls -A "$DATA")"
owner=$(stat -c %u "$DATA/mlflow.db")
[ "$owner" = "$uid" ] || die "mlflow.db belongs to uid $owner, not to the container user $uid"
python3 - "$DATA/mlflow.db" "$commit" <<'EOF' || die "the MLflow store in $DATA does not hold a finished run with eval/episode_reward"
import sqlite3
import sys

db = sqlite3.connect(f"file:{sys.argv[1]}?mode=ro", uri=True)
runs = db.execute("SELECT run_uuid, name, status FROM runs").fetchall()
assert len(runs) == 1, f"expected one run, found {runs}"
run_id, name, status = runs[0]
assert status == "FINISHED", f"run {name} ({run_id}) is {status}"
evals = db.execute(
    "SELECT step, value FROM metrics WHERE run_uuid = ? AND key = 'eval/episode_reward' ORDER BY step",
    (run_id,),
).fetchall()
assert evals, f"run {name} has no eval/episode_reward"
(tag,) = db.execute("SELECT value FROM tags WHERE run_uuid = ? AND key = 'git_commit'", (run_id,)).fetchone()
assert tag == sys.argv[2], f"run {name}: git_commit tag {tag!r}, built from {sys.argv[2]!r}"
print(f"docker-smoke:    run {name} ({run_id}) FINISHED; eval/episode_reward {evals}")
EOF
phase_end "(mounted folder: $(cd "$DATA" && ls -A | tr '\n' ' '))"

total=$(since "$T_START")
echo "docker-smoke: PASSED in ${total}s; image $IMAGE ${size_mb} MB"
printf '  %s\n' "${PHASES[@]}"
[ "${SHIFTNORM_DOCKER_KEEP:-0}" = 1 ] && log "kept the mounted folder: $DATA"
exit 0
