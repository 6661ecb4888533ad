#!/usr/bin/env bash
# Set up everything the test suite needs on a fresh machine, then run the whole suite.
# Used by the README and by CI (.ci/run). Safe to rerun.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --test
. .venv/bin/activate
exec python -m pytest -n "${PYTEST_WORKERS:-2}" "$@"
