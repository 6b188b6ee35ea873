#!/usr/bin/env bash
# Step 6 of the Docker smoke: the built image runs as its non-root user, and `docker run IMAGE` with
# no arguments prints shiftnorm-train's help (the image's CMD through its entry point).
#
# Writes IMAGE_UID and IMAGE_GID (the container user) to $SMOKE_STATE.
# Exit status: 0 passed; else failed.
set -euo pipefail
# shellcheck source=scripts/docker/lib.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"

image_user
state_set IMAGE_UID "$IMAGE_UID"
state_set IMAGE_GID "$IMAGE_GID"
[ "$(docker run --rm --network none "$IMAGE" id -u)" = "$IMAGE_UID" ] ||
    die "the container does not run as uid $IMAGE_UID"
docker run --rm --network none "$IMAGE" >"$LOGS/help.log" 2>&1 || {
    show_log "$LOGS/help.log" 30
    die "'docker run $IMAGE' (its help) failed"
}
# Hydra's help lists each config group with its options ("preset: drqv2_walker, quick").
grep -Eq '^preset: (.*, )?quick(,|$)' "$LOGS/help.log" || {
    show_log "$LOGS/help.log" 30
    die "'docker run $IMAGE' did not print shiftnorm-train's help"
}
note "(runs as uid $IMAGE_UID; 'docker run $IMAGE' prints the help)"
