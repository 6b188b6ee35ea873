#!/usr/bin/env bash
# Stop every daemon scripts/cluster/up.sh started (recorded in $CLUSTER_DIR/pids), newest first;
# jobs still in the queue are cancelled first. Safe to run twice, or after a failed up.sh.
set -uo pipefail
here=$(cd "$(dirname "$0")" && pwd)
source "$here/common.sh"
[ -f "$CLUSTER_DIR/pids" ] || exit 0
if grep -q "^slurmctld " "$CLUSTER_DIR/pids"; then
    timeout 10 scancel --full --signal=KILL --user=root 2>/dev/null
    timeout 10 scancel --user=root 2>/dev/null
fi
tac "$CLUSTER_DIR/pids" | while read -r name pid; do
    case "$name" in
        postgres) runuser -u postgres -- "$PG_BIN/pg_ctl" -D "$CLUSTER_DIR/pg" -m fast -w stop >/dev/null 2>&1 ;;
        mlflow) kill -TERM -- "-$pid" 2>/dev/null || kill -TERM "$pid" 2>/dev/null ;;
        *) kill -TERM "$pid" 2>/dev/null ;;
    esac
    for _ in $(seq 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    if kill -0 "$pid" 2>/dev/null; then
        kill -KILL -- "-$pid" 2>/dev/null; kill -KILL "$pid" 2>/dev/null
        say "$name ($pid) did not stop on SIGTERM: killed"
    fi
done
# job steps that outlived slurmd (proctrack/linuxproc tracks them by parent pid only); only where this
# cluster had a slurmd, never another Slurm's steps
if grep -q "^slurmd " "$CLUSTER_DIR/pids"; then pkill -KILL -f "slurmstepd: \[" 2>/dev/null; fi
rm -f "$CLUSTER_DIR/pids" "$CLUSTER_DIR/owner"
say "stopped"
