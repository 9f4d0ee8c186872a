#!/usr/bin/env bash
# The README's test command (and all that .ci/run runs): the linter and the test suite.
# On a fresh clone it first sets everything up (scripts/setup.sh --no-run: no quick-start run).
#
#   bash scripts/test.sh            the default tier: every test not marked slow (CI runs this)
#   bash scripts/test.sh --slow     the slow tier only (run it, with the default tier, before any results commit)
#   bash scripts/test.sh --all      both tiers
#
# Other arguments go to pytest (e.g. a test file, -k NAME, -x).  The closing line gives the wall time.
set -euo pipefail
cd "$(dirname "$0")/.."
start=$(date +%s)
tier=()
args=()
for a in "$@"; do
  case "$a" in
    --slow) tier=(-m slow) ;;
    --all) tier=(-m "") ;;
    *) args+=("$a") ;;
  esac
done
report() { echo "tests took $(( $(date +%s) - start )) s"; }
trap report EXIT
if [[ ! -x .venv/bin/pytest || ! -x .venv/bin/ruff ]]; then
  bash scripts/setup.sh --no-run
fi
.venv/bin/ruff check .
.venv/bin/python -m pytest -q "${tier[@]}" "${args[@]}"
