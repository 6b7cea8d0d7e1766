#!/usr/bin/env bash
# Run lint, types and the test suite against the newest releases pyproject.toml allows
# (ignoring constraints.txt), to see what a refresh of the lock would bring.
#   bash scripts/test-latest.sh [pytest args...]
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null 2>&1 || PY=python3
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$PY" -m venv "$tmp/venv"
. "$tmp/venv/bin/activate"
python -m pip install --quiet --upgrade pip
python -m pip install --quiet --upgrade ".[dev,ray,gym]"
python -m pip freeze | grep -i -E '^(mujoco|pin|numpy|scipy|rerun-sdk|ray)=='
mypy
lint-imports
pytest -q "$@"
