#!/usr/bin/env bash
# Download every pinned package of docker/constraints.txt into docker/wheels/ with this machine's
# pip, for an image build that needs no network inside the build (PIP_NO_INDEX=1):
#
#   docker/fetch-wheels.sh && PIP_NO_INDEX=1 docker-compose build
#
# The wheels are for CPython 3.11 on Linux x86_64 (the image's platform).
set -euo pipefail
cd "$(dirname "$0")"
python -m pip download --quiet --no-deps --dest wheels \
    --only-binary=:all: --python-version 3.11 --implementation cp --abi cp311 \
    --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 \
    --platform manylinux2014_x86_64 --platform linux_x86_64 --platform any \
    -r constraints.txt
ls wheels/*.whl | wc -l | xargs echo "wheels in docker/wheels:"
