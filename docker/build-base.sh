#!/usr/bin/env bash
# Builds the local base image simrob-base:bookworm from Debian packages, with no container registry.
#
# debootstrap makes a minimal Debian bookworm root file system with python3, python3-venv,
# python3-pip and ca-certificates, and `docker import` turns it into an image. Nothing is done
# when the image already exists (FORCE=1 rebuilds it). Runs as root, non-interactively; the root
# file system is made under .docker-base/ (gitignored) and removed once imported.
#
# Environment:
#   BASE_IMAGE  tag to build (default simrob-base:bookworm)
#   MIRROR      Debian mirror URI (default: the first bookworm URI in the machine's apt sources)
#   FORCE=1     rebuild even when the image exists
set -euo pipefail

IMAGE="${BASE_IMAGE:-simrob-base:bookworm}"
SUITE=bookworm
PACKAGES=python3,python3-venv,python3-pip,ca-certificates
REPO_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
WORK_DIR="$REPO_DIR/.docker-base"

log() { printf 'build-base: %s\n' "$*" >&2; }
die() { log "error: $*"; exit 1; }

command -v docker >/dev/null || die "docker is not installed; install Docker Engine first"
docker info >/dev/null 2>&1 || die "the Docker daemon is not reachable; start it (e.g. 'service docker start')"

if [[ "${FORCE:-0}" != 1 ]] && docker image inspect "$IMAGE" >/dev/null 2>&1; then
    log "$IMAGE already exists; nothing to do (FORCE=1 rebuilds it)"
    exit 0
fi

[[ "$(id -u)" == 0 ]] || die "debootstrap needs root; run it as root (sudo $0)"

# Prints the first URI of the apt sources that serves the suite itself (not -updates/-security).
apt_mirror() {
    local f
    for f in /etc/apt/sources.list.d/*.sources; do
        [[ -r "$f" ]] || continue
        # deb822: a stanza's URIs and Suites lines; stanzas are separated by blank lines.
        awk -v suite="$SUITE" '
            function flush() { if (uri != "" && has) { print uri; found = 1; exit } uri = ""; has = 0 }
            /^[[:space:]]*$/ { flush(); next }
            /^URIs:/   { uri = $2 }
            /^Suites:/ { for (i = 2; i <= NF; i++) if ($i == suite) has = 1 }
            /^Enabled:[[:space:]]*no/ { uri = ""; has = 0 }
            END { if (!found) flush() }
        ' "$f"
    done
    for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list; do
        [[ -r "$f" ]] || continue
        # one-line form: deb [options] URI SUITE COMPONENTS...
        sed -E 's/\[[^]]*\]//' "$f" | awk -v suite="$SUITE" '$1 == "deb" && $3 == suite { print $2 }'
    done
}

MIRROR="${MIRROR:-$(apt_mirror | awk 'NR == 1')}"
[[ -n "$MIRROR" ]] || die "no Debian $SUITE mirror in /etc/apt/sources.list{,.d}; set MIRROR=http://<mirror>/debian"
log "mirror: $MIRROR"

if ! command -v debootstrap >/dev/null; then
    log "installing debootstrap"
    export DEBIAN_FRONTEND=noninteractive
    apt-get install -y -q debootstrap >/dev/null 2>&1 \
        || { apt-get update -q >/dev/null && apt-get install -y -q debootstrap >/dev/null; } \
        || die "apt-get could not install debootstrap"
fi

mkdir -p "$WORK_DIR"
ROOTFS="$(mktemp -d "$WORK_DIR/rootfs.XXXXXX")"
trap 'rm -rf "$ROOTFS"' EXIT

log "debootstrap $SUITE into $ROOTFS"
debootstrap --variant=minbase --include="$PACKAGES" "$SUITE" "$ROOTFS" "$MIRROR" \
    >"$WORK_DIR/debootstrap.log" 2>&1 \
    || die "debootstrap failed; see $WORK_DIR/debootstrap.log"

# Downloaded packages and logs are not needed in the image.
rm -rf "$ROOTFS"/var/cache/apt/archives/*.deb "$ROOTFS"/var/lib/apt/lists/* \
       "$ROOTFS"/var/log/*.log "$ROOTFS"/debootstrap

# Certificate authorities added on this machine (a TLS-inspecting proxy's, say) are trusted inside
# the image too, so that pip in `docker build` reaches PyPI as it does on the host.
LOCAL_CA_DIR=/usr/local/share/ca-certificates
if compgen -G "$LOCAL_CA_DIR/*" >/dev/null; then
    log "adding the machine's local CA certificates from $LOCAL_CA_DIR"
    cp -a "$LOCAL_CA_DIR/." "$ROOTFS$LOCAL_CA_DIR/"
    chroot "$ROOTFS" update-ca-certificates >/dev/null 2>&1 \
        || die "update-ca-certificates failed inside the root file system"
fi

log "importing as $IMAGE"
tar -C "$ROOTFS" --numeric-owner -c . | docker import \
    --change 'ENV LANG=C.UTF-8' \
    --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'CMD ["/bin/bash"]' \
    --message "debootstrap --variant=minbase $SUITE from $MIRROR" \
    - "$IMAGE" >/dev/null

log "built $IMAGE ($(docker image inspect -f '{{.Size}}' "$IMAGE" | awk '{ printf "%.0f MB", $1 / 1e6 }'))"
