#!/usr/bin/env bash
# Creates the repository's Python environment, .venv (git-ignored), with the pinned packages of
# scripts/python/requirements.txt: the iceoryx2 bindings for scripts/python/publish_mask.py and
# the system test that runs it, and iDynTree with icub-models for the kinematics tests. Idempotent: an existing .venv is reused and brought up to date.
#
# Usage: scripts/python/setup-venv.sh            (PYTHON=python3.12 to choose the interpreter)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
venv="$repo/.venv"
python="${PYTHON:-python3}"

if [ ! -x "$venv/bin/python" ]; then
    echo "creating $venv with $("$python" --version 2>&1)"
    "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    -r "$here/requirements.txt"
# The iolite_ports package of this folder (reinstalled each time, so it is the checkout's).
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps "$here"
# Fail here, not in a test, if the bindings cannot be loaded.
"$venv/bin/python" -c 'import sys, iceoryx2, numpy, idyntree.bindings, icub_models, iolite_ports; print("iceoryx2, iolite_ports, iDynTree and icub-models ready in", sys.prefix)'
