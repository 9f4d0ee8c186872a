#!/usr/bin/env bash
# The README's test command (and all that .ci/run runs): the linter and the test suite.
# On a fresh clone it first sets everything up (scripts/setup.sh --no-run: no quick-start run).
#
#   bash scripts/test.sh            the default tier: every test not marked slow (CI runs this)
#   bash scripts/test.sh --slow     the slow tier only (run it, with the default tier, before any results commit)
#   bash scripts/test.sh --all      both tiers
#
# Other arguments go to pytest (e.g. a test file, -k NAME, -x).  The closing line gives the wall time.
# Tests run in parallel (pytest-xdist, one file per worker at a time so that the envs a file builds
# are built once): PERIA_TEST_WORKERS workers, default min(cores, 4); 0 or a -n of your own to choose.
# docs/testing.md has the tiers, the time budget and the measurements.
set -euo pipefail
cd "$(dirname "$0")/.."
start=$(date +%s)
tier=()
args=()
par=()
own_n=0
for a in "$@"; do
  case "$a" in
    --slow) tier=(-m slow) ;;
    --all) tier=(-m "") ;;
    -n|-n*|--numprocesses*) own_n=1; args+=("$a") ;;
    *) args+=("$a") ;;
  esac
done
report() { echo "tests took $(( $(date +%s) - start )) s"; }
trap report EXIT
if [[ ! -x .venv/bin/pytest || ! -x .venv/bin/ruff ]]; then
  bash scripts/setup.sh --no-run
fi
.venv/bin/ruff check .
workers=${PERIA_TEST_WORKERS:-$(( $(nproc) < 4 ? $(nproc) : 4 ))}
if [[ $own_n == 0 && $workers -gt 1 ]]; then
  if .venv/bin/python -c "import xdist" 2>/dev/null; then
    par=(-n "$workers" --dist loadfile)
  else
    echo "pytest-xdist is not installed (pip install -e '.[dev]'): running the tests in one process" >&2
  fi
fi
.venv/bin/python -m pytest -q "${par[@]}" "${tier[@]}" "${args[@]}"
