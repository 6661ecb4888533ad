#!/usr/bin/env bash
# Set up everything the test suite needs on a fresh machine, then run the whole suite.
# Used by the README and by CI (.ci/run). Safe to rerun.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --test
. .venv/bin/activate
# property tests run derandomized (tests/conftest.py: the ci hypothesis profile); random
# exploration is scripts/fuzz_long.py --properties
exec python -m pytest -n "${PYTEST_WORKERS:-2}" --hypothesis-profile=ci "$@"
