#!/usr/bin/env bash
# `make fresh-machine-check`: the README followed word for word on a fresh Debian bookworm with
# nothing installed (the Docker smoke's debootstrap minbase, as root, so without `sudo`): the
# README's apt line (read from README.md), then `git clone`, `make train` and `make test-fast`
# (`FRESH_TEST=test` runs `make test`). The container uses the host's network, and this network's
# TLS proxy certificate and local CPU torch wheel (/opt/wheels) as the host's pip does.
# Exit status: 0 passed; 77 skipped (no Docker daemon); else failed. Not in CI (~10 minutes).
set -euo pipefail
STEPS=$(cd "$(dirname "${BASH_SOURCE[0]}")/docker" && pwd)
# shellcheck source=scripts/docker/lib.sh
source "$STEPS/lib.sh"
SMOKE_STATE=$(mktemp "${TMPDIR:-/tmp}/shiftnorm-fresh-state.XXXXXX")
export SMOKE_STATE
stop_daemon_at_exit
bash "$STEPS/start_dockerd.sh"
# shellcheck source=/dev/null
source "$SMOKE_STATE"
if [ -n "${DOCKER_HOST:-}" ]; then export DOCKER_HOST; fi
bash "$STEPS/build_base.sh"
# shellcheck source=/dev/null
source "$SMOKE_STATE"
apt_line=$(grep -m1 -o 'sudo apt-get install -y [^`]*' "$REPO/README.md" | sed 's/^sudo //')
[ -n "$apt_line" ] || die "no 'sudo apt-get install' line in README.md"
log "fresh machine: $apt_line; git clone; make train; make ${FRESH_TEST:-test-fast}"
mounts=(-v "$REPO:/src:ro")
env_args=()
if [ -f /etc/ssl/certs/ca-certificates.crt ]; then
    mounts+=(-v /etc/ssl/certs/ca-certificates.crt:/host-ca.crt:ro)
    env_args+=(-e PIP_CERT=/host-ca.crt)
fi
if [ -d /opt/wheels ]; then
    mounts+=(-v /opt/wheels:/opt/wheels:ro)
    env_args+=(-e PIP_FIND_LINKS=/opt/wheels)
fi
docker run --rm --network host "${mounts[@]}" "${env_args[@]}" -e MUJOCO_GL=egl "$BASE" bash -euxc "
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    $apt_line
    git clone -q /src /work && cd /work
    make train
    make ${FRESH_TEST:-test-fast}
" >"$LOGS/fresh-machine.log" 2>&1 || { show_log "$LOGS/fresh-machine.log" 40; die "the README's steps failed on a fresh Debian (log: $LOGS/fresh-machine.log)"; }
grep -a -E "FINISHED at|passed" "$LOGS/fresh-machine.log" | tail -n 3
log "fresh machine: PASSED (log: $LOGS/fresh-machine.log)"
