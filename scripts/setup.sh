#!/usr/bin/env bash
# Set up everything ftedge needs on a fresh Debian machine, idempotently:
#   .venv/                     Python 3.11 venv with requirements.txt's pins + ftedge (editable)
#   third_party/onnxruntime/   ONNX Runtime C SDK (headers + the wheel's libonnxruntime)
# A second run with nothing changed only checks its stamps.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3.11}
VENV=.venv
STAMP=$VENV/.ftedge-setup

if ! command -v "$PYTHON" >/dev/null 2>&1; then
    echo "setup: $PYTHON not found; install Python 3.11 or pass PYTHON=/path/to/python3.11" >&2
    exit 1
fi
for tool in apt-get dpkg-deb cc; do
    if ! command -v "$tool" >/dev/null 2>&1; then
        echo "setup: $tool not found; this set-up needs a Debian system with a C compiler (apt-get install build-essential)" >&2
        exit 1
    fi
done

want=$(cat requirements.txt pyproject.toml | sha256sum | cut -d' ' -f1)
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$want" ]; then
    echo "setup: installing the Python environment into $VENV (first time: a few minutes)"
    [ -x "$VENV/bin/python" ] || "$PYTHON" -m venv "$VENV"
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r requirements.txt
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps -e .
    echo "$want" > "$STAMP"
else
    echo "setup: Python environment up to date"
fi

"$VENV/bin/python" scripts/fetch_ort_sdk.py --root third_party/onnxruntime
