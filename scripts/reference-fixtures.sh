#!/usr/bin/env bash
# Regenerates tests/data/reference-fixtures/ with OpenCV and numpy at pinned versions, in a
# virtual environment under target/ (CI does not run this; the outputs are committed).
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/reference-fixtures-venv
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet numpy==2.4.6 opencv-python-headless==5.1.0.95
fi
"$venv/bin/python" scripts/reference-fixtures.py tests/data/reference-fixtures
