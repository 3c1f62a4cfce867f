#!/usr/bin/env bash
# Builds an arm64 (aarch64) Debian bookworm root file system that runs simrob roles under qemu-user-static:
# debootstrap --foreign on this machine, the second stage emulated, then a Python venv in /opt/venv with
# the wheels a control role needs (the localizer's, and what the scenario loader imports to check every
# role; embreex, the world's ray tracer, has no arm64 wheel, so the world does not run there).
#
#   sudo docker/build-arm64-root.sh [ROOT]        # default ROOT: build/arm64-root (gitignored)
#
# Needs root, debootstrap and qemu-user-static with binfmt_misc (it mounts binfmt_misc and enables
# qemu-aarch64 when they are not yet). Nothing is done when ROOT/opt/venv/.installed exists (FORCE=1
# rebuilds). Environment: MIRROR (default http://deb.debian.org/debian).
set -euo pipefail

REPO_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
ROOT="${1:-$REPO_DIR/build/arm64-root}"
SUITE=bookworm
PACKAGES=python3,python3-venv,ca-certificates
# The distributions `simrob node` of a control role imports (with their own dependencies, pinned by
# constraints.txt): the loader checks every role of the scenario, and the CLI's parser imports the report.
WHEELS=(numpy msgpack eclipse-zenoh pyyaml trimesh scipy shapely ezdxf pillow tcod matplotlib)

log() { printf 'build-arm64-root: %s\n' "$*" >&2; }
die() { log "error: $*"; exit 1; }

[[ "$(id -u)" == 0 ]] || die "debootstrap and chroot need root; run it as root"
command -v debootstrap >/dev/null || die "debootstrap is missing (apt-get install debootstrap)"
QEMU="$(command -v qemu-aarch64-static)" || die "qemu-user-static is missing (apt-get install qemu-user-static)"

if [[ "${FORCE:-0}" != 1 && -e "$ROOT/opt/venv/.installed" ]]; then
    log "$ROOT is built; nothing to do (FORCE=1 rebuilds it)"
    exit 0
fi

# Emulation of aarch64 binaries, also inside the chroot (the F flag opens the interpreter at registration).
if [[ ! -e /proc/sys/fs/binfmt_misc/register ]]; then
    mount -t binfmt_misc binfmt_misc /proc/sys/fs/binfmt_misc || die "cannot mount binfmt_misc"
fi
if [[ ! -e /proc/sys/fs/binfmt_misc/qemu-aarch64 ]]; then
    command -v update-binfmts >/dev/null || die "binfmt-support is missing (apt-get install binfmt-support)"
    update-binfmts --enable qemu-aarch64 || die "cannot enable qemu-aarch64 in binfmt_misc"
fi

MIRROR="${MIRROR:-http://deb.debian.org/debian}"
log "mirror: $MIRROR"

if [[ ! -x "$ROOT/usr/bin/python3" ]]; then
    rm -rf "$ROOT"
    mkdir -p "$ROOT"
    log "first stage (downloads, on this machine)"
    debootstrap --foreign --arch arm64 --variant=minbase --include="$PACKAGES" "$SUITE" "$ROOT" "$MIRROR"
fi
if [[ -d "$ROOT/debootstrap" ]]; then      # the second stage removes it when it has finished
    cp "$QEMU" "$ROOT/usr/bin/"
    log "second stage (emulated)"
    chroot "$ROOT" /debootstrap/debootstrap --second-stage
fi
[[ "$(chroot "$ROOT" uname -m)" == aarch64 ]] || die "the chroot does not run as aarch64"

# The wheels are fetched here, natively, for aarch64 (pip's own settings: index, certificates), and
# installed in the chroot from that folder with no network.
PIP="${PIP:-$REPO_DIR/.venv/bin/pip}"
[[ -x "$PIP" ]] || die "no pip at $PIP (make setup, or set PIP=/path/to/pip)"
PLATFORMS=(--platform manylinux2014_aarch64)
for minor in $(seq 17 36); do PLATFORMS+=(--platform "manylinux_2_${minor}_aarch64"); done   # bookworm: glibc 2.36
rm -rf "$ROOT/tmp/wheels"
log "aarch64 wheels (downloaded here)"
"$PIP" download -q --disable-pip-version-check --only-binary=:all: "${PLATFORMS[@]}" --python-version 3.11 \
    --implementation cp -c "$REPO_DIR/constraints.txt" -d "$ROOT/tmp/wheels" "${WHEELS[@]}"
log "venv (emulated pip, offline)"
chroot "$ROOT" python3 -m venv /opt/venv
env -u PIP_FIND_LINKS chroot "$ROOT" /opt/venv/bin/pip install -q --disable-pip-version-check --no-index --find-links /tmp/wheels \
    "${WHEELS[@]}"
rm -rf "$ROOT/tmp/wheels"
chroot "$ROOT" /opt/venv/bin/python -c "import numpy, zenoh, scipy, trimesh, shapely, ezdxf, tcod, matplotlib" \
    || die "the venv in $ROOT cannot import the roles' dependencies"
touch "$ROOT/opt/venv/.installed"
log "done: $ROOT ($(du -sh "$ROOT" | cut -f1))"
