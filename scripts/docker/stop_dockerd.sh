#!/usr/bin/env bash
# Stop the private dockerd that start_dockerd.sh started (if it did) and remove what it made: the
# exec root, and the temporary data root (a tmpfs is unmounted); a SHIFTNORM_DOCKER_DATA_ROOT is
# kept. Reads the state file start_dockerd.sh wrote; does nothing for a daemon it did not start.
# Safe to call more than once, and after a start that stopped half-way (the orchestrator's EXIT
# trap calls it whatever happened).
#
# Usage: stop_dockerd.sh STATE_FILE. Exit status: 0 (it reports what it could not undo).
set -euo pipefail
# shellcheck source=scripts/docker/lib.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"

DAEMON_PID='' EXEC_ROOT='' DAEMON_ROOT='' REMOVE_DAEMON_ROOT=0 TMPFS_ROOT=0
# shellcheck source=/dev/null
[ -f "${1:-}" ] && source "$1"
set +e

# Unmount anything still mounted below $1 (dockerd unmounts its own on a clean stop), deepest first.
unmount_below() {
    awk -v r="$1/" 'index($2, r) == 1 { print $2 }' /proc/self/mounts | sort -r |
        while read -r m; do umount -l "$m"; done
}

if [ -n "$DAEMON_PID" ] && alive "$DAEMON_PID"; then
    log "stopping the dockerd the smoke test started (pid $DAEMON_PID)"
    kill -TERM "$DAEMON_PID"
    for _ in $(seq 60); do
        alive "$DAEMON_PID" || break
        sleep 0.5
    done
    if alive "$DAEMON_PID"; then
        log "dockerd did not stop in 30 s: SIGKILL"
        kill -KILL "$DAEMON_PID"
        sleep 1
    fi
fi
if [ -n "$EXEC_ROOT" ] && [ -d "$EXEC_ROOT" ]; then
    unmount_below "$EXEC_ROOT"
    rm -rf "$EXEC_ROOT"
fi
if [ "$REMOVE_DAEMON_ROOT" = 1 ] && [ -n "$DAEMON_ROOT" ] && [ -d "$DAEMON_ROOT" ]; then
    unmount_below "$DAEMON_ROOT"
    if [ "$TMPFS_ROOT" = 1 ]; then
        umount "$DAEMON_ROOT" || umount -l "$DAEMON_ROOT"
        rmdir "$DAEMON_ROOT"
    else
        rm -rf "$DAEMON_ROOT"
    fi
fi
exit 0
