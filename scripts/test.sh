#!/usr/bin/env bash
# Runs the test suite (after scripts/setup.sh) plus the linter.
set -euo pipefail
cd "$(dirname "$0")/.."
.venv/bin/ruff check .
.venv/bin/python -m pytest -q "$@"
