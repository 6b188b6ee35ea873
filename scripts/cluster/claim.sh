#!/usr/bin/env bash
# Make $CLUSTER_DIR free for scripts/cluster/up.sh. A cluster recorded there (pids) is either in use, and
# this exits 1 in one line, or left behind by an earlier run, and this stops it (down.sh) and exits 0:
#   - up.sh records its owner (SHIFTNORM_CLUSTER_OWNER: the process that will stop the cluster, e.g.
#     the smoke) in $CLUSTER_DIR/owner as "pid start-time". A cluster whose owner is gone was left
#     behind (a killed smoke, whose EXIT trap never ran), whatever of it still runs;
#   - a cluster started by hand has no owner: it is in use while any daemon it recorded runs.
set -uo pipefail
here=$(cd "$(dirname "$0")" && pwd)
source "$here/common.sh"
[ -f "$CLUSTER_DIR/pids" ] || exit 0
why=""
if [ -s "$CLUSTER_DIR/owner" ]; then
    read -r owner started < "$CLUSTER_DIR/owner"
    if [ "$(proc_start "$owner")" = "$started" ]; then
        say "FAILED: the cluster in $CLUSTER_DIR is in use by process $owner, which will stop it (wait for it, or run scripts/cluster/down.sh)"
        exit 1
    fi
    why="its owner, process $owner, is gone"
else
    while read -r name pid; do
        if kill -0 "$pid" 2>/dev/null; then
            say "FAILED: the cluster in $CLUSTER_DIR, started by hand, is still running ($name, pid $pid): run scripts/cluster/down.sh"
            exit 1
        fi
    done < "$CLUSTER_DIR/pids"
    why="none of its daemons runs"
fi
say "a cluster left behind by an earlier run is recorded in $CLUSTER_DIR ($why): stopping it"
bash "$here/down.sh"
