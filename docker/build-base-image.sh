#!/usr/bin/env bash
# Build a stand-in for the Dockerfile's base image from Debian's packages, for machines that
# reach Debian's package archive but not a container registry.
#
#   docker/build-base-image.sh [TAG]      # TAG default: the Dockerfile's BASE_IMAGE
#
# The official python:3.11-slim-bookworm is Debian 12 (bookworm) with CPython 3.11 in
# /usr/local and pip on the PATH. The stand-in is Debian 12 (minbase, by debootstrap) with
# Debian's own python3 (3.11) as a virtual environment rooted at /usr/local, so that `python`
# and `pip` are found on the PATH as in the official image, and tagged with the base's name:
# the Dockerfile then builds unchanged. Needs root, debootstrap and a running Docker engine.
#
# DEBIAN_MIRROR (default http://deb.debian.org/debian) names the archive to bootstrap from.
set -euo pipefail
cd "$(dirname "$0")/.."
tag="${1:-$(sed -n 's/^ARG BASE_IMAGE=//p' Dockerfile | head -n 1)}"
mirror="${DEBIAN_MIRROR:-http://deb.debian.org/debian}"
suite=bookworm

if docker image inspect "$tag" > /dev/null 2>&1 && [ "${FORCE:-0}" != 1 ]; then
    echo "image $tag exists (FORCE=1 to rebuild)"
    exit 0
fi
command -v debootstrap > /dev/null || {
    echo "debootstrap is missing: apt-get install -y debootstrap" >&2
    exit 1
}
root="$(mktemp -d)"
trap 'rm -rf "$root"' EXIT
debootstrap --variant=minbase --include=python3,python3-venv,ca-certificates \
    "$suite" "$root" "$mirror"
# the layout of the official image: python, python3 and pip in /usr/local/bin
chroot "$root" python3 -m venv /usr/local
chroot "$root" /usr/local/bin/python -m pip --version
chroot "$root" apt-get clean
rm -rf "$root"/var/lib/apt/lists/* "$root"/var/cache/apt/*.bin "$root"/tmp/*
tar -C "$root" --numeric-owner -c . \
    | docker import \
        --change 'ENV LANG=C.UTF-8' \
        --change 'ENV PATH=/usr/local/bin:/usr/local/sbin:/usr/sbin:/usr/bin:/sbin:/bin' \
        --change 'CMD ["python3"]' \
        - "$tag"
docker run --rm "$tag" python -c 'import sys, platform; print(sys.version); print(platform.freedesktop_os_release()["PRETTY_NAME"])'
echo "tagged $tag (a stand-in built from Debian $suite packages)"
