#!/usr/bin/env bash
# The README's test command (and all that .ci/run runs): the linter and the test suite.
# On a fresh clone it first sets everything up (scripts/setup.sh --no-run: no quick-start run).
set -euo pipefail
cd "$(dirname "$0")/.."
if [[ ! -x .venv/bin/pytest || ! -x .venv/bin/ruff ]]; then
  bash scripts/setup.sh --no-run
fi
.venv/bin/ruff check .
.venv/bin/python -m pytest -q "$@"
