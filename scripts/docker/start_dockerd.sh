#!/usr/bin/env bash
# Step 2 of the Docker smoke: make sure a Docker daemon answers. The one at $DOCKER_HOST (or the
# default socket) if it does; else, as root, start a private dockerd: its own socket and exec root
# under a temp dir, a temporary data root (a tmpfs where memory allows) or SHIFTNORM_DOCKER_DATA_ROOT,
# no bridge and no iptables changes. It keeps running after this script: stop_dockerd.sh stops it
# and removes its folders, from what this script writes to $SMOKE_STATE (DOCKER_HOST, DAEMON_PID,
# EXEC_ROOT, DAEMON_ROOT, REMOVE_DAEMON_ROOT, TMPFS_ROOT), each as soon as it exists.
#
# Exit status: 0 a daemon answers; 77 skipped (none answers and none can be started); else failed.
# Environment: SMOKE_STATE (required), SHIFTNORM_DOCKER_DATA_ROOT, SHIFTNORM_DOCKER_TMPFS (see
# scripts/docker_smoke.sh).
set -euo pipefail
# shellcheck source=scripts/docker/lib.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
[ -n "${SMOKE_STATE:-}" ] || die "SMOKE_STATE must name the file that stop_dockerd.sh reads"

if daemon_answers; then
    log "using the Docker daemon that answers at ${DOCKER_HOST:-the default socket}"
    note "(an existing daemon at ${DOCKER_HOST:-the default socket})"
    exit 0
fi
[ "$(id -u)" = 0 ] || skip "no Docker daemon answers and starting dockerd needs root"
command -v dockerd >/dev/null 2>&1 || skip "no Docker daemon answers and there is no dockerd"

TMPFS_ROOT=0
if [ -n "${SHIFTNORM_DOCKER_DATA_ROOT:-}" ]; then
    DAEMON_ROOT=$SHIFTNORM_DOCKER_DATA_ROOT
    mkdir -p "$DAEMON_ROOT"
    state_set DAEMON_ROOT "$DAEMON_ROOT"
else
    DAEMON_ROOT=$(mktemp -d "${TMPDIR:-/tmp}/shiftnorm-dockerd.XXXXXX")
    state_set DAEMON_ROOT "$DAEMON_ROOT"
    state_set REMOVE_DAEMON_ROOT 1
    # On tmpfs where memory allows (it needs ~6 GB): faster layers, and removing ~5 GB of small
    # files from disk afterwards takes minutes on this machine, unmounting no time.
    avail_kb=$(awk '/^MemAvailable:/ { print $2 }' /proc/meminfo)
    case "${SHIFTNORM_DOCKER_TMPFS:-auto}" in
        0) ;;
        1) TMPFS_ROOT=1 ;;
        *) [ "${avail_kb:-0}" -ge $((12 * 1024 * 1024)) ] && TMPFS_ROOT=1 ;;
    esac
    if [ "$TMPFS_ROOT" = 1 ]; then
        if mount -t tmpfs -o "size=$((${avail_kb:-0} * 3 / 4))k,mode=0711" shiftnorm-dockerd "$DAEMON_ROOT"; then
            state_set TMPFS_ROOT 1
        else
            TMPFS_ROOT=0
        fi
    fi
fi
# The exec root (sockets, runtime state) stays short and temporary even for a kept data root.
EXEC_ROOT=$(mktemp -d /tmp/snd-exec.XXXXXX)
state_set EXEC_ROOT "$EXEC_ROOT"
mkdir -p "$DAEMON_ROOT/data"
export DOCKER_HOST="unix://$EXEC_ROOT/docker.sock"
state_set DOCKER_HOST "$DOCKER_HOST"
dockerd --data-root "$DAEMON_ROOT/data" --exec-root "$EXEC_ROOT/exec" \
    --pidfile "$EXEC_ROOT/dockerd.pid" --host "$DOCKER_HOST" \
    --bridge none --iptables=false --ip-masq=false >"$LOGS/dockerd.log" 2>&1 &
DAEMON_PID=$!
state_set DAEMON_PID "$DAEMON_PID"
for _ in $(seq 120); do
    daemon_answers && break
    alive "$DAEMON_PID" || break
    sleep 0.5
done
if ! daemon_answers; then
    show_log "$LOGS/dockerd.log" 20
    skip "could not start dockerd (log: $LOGS/dockerd.log)"
fi
where="data root $DAEMON_ROOT/data$([ "$TMPFS_ROOT" = 1 ] && echo ' (tmpfs)' || true)"  # (|| true: set -e would end the script here without a tmpfs)
log "started dockerd pid $DAEMON_PID, $where, $DOCKER_HOST"
note "(private dockerd pid $DAEMON_PID, $where)"
