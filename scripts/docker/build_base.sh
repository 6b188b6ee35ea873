#!/usr/bin/env bash
# Step 3 of the Docker smoke: provide the image's base without any registry. A local Debian
# bookworm (debootstrap --variant=minbase from this machine's own Debian mirror, with its apt
# sources and settings, then `docker import`), made once: the rootfs tarball is cached in
# $SHIFTNORM_DOCKER_CACHE and the image is reused while the daemon has it. SHIFTNORM_DOCKER_BASE
# names a registry image to use instead (e.g. debian:bookworm-slim where Docker Hub can be reached).
#
# Writes BASE (the image to build on) to $SMOKE_STATE.
# Exit status: 0 done; else failed.
set -euo pipefail
# shellcheck source=scripts/docker/lib.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"

if [ -n "${SHIFTNORM_DOCKER_BASE:-}" ]; then
    state_set BASE "$SHIFTNORM_DOCKER_BASE"
    note "($SHIFTNORM_DOCKER_BASE, from its registry)"
    exit 0
fi
state_set BASE "$LOCAL_BASE"
if docker image inspect "$LOCAL_BASE" >/dev/null 2>&1; then
    note "($LOCAL_BASE, already in the daemon)"
    exit 0
fi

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
    # Written beside the final name and renamed: an interrupted run never leaves a partial tarball
    # that the next one would take for the cache.
    tar -C "$ROOTFS" --numeric-owner -cf "$TARBALL.tmp" .
    mv "$TARBALL.tmp" "$TARBALL"
    rm -rf "$ROOTFS"
    how="debootstrap from $mirror, imported"
fi
# An imported image has no environment at all: give it Debian's PATH.
docker import \
    --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    "$TARBALL" "$LOCAL_BASE" >/dev/null
note "($LOCAL_BASE, $how)"
