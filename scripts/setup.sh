#!/usr/bin/env bash
# Create .venv and install meshtool. With --test also the test tools: pytest, hypothesis,
# the Khronos glTF-Validator (npm) and Debian's chromium (for the report screenshot test).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then "$PY" -m venv .venv; fi
. .venv/bin/activate
python -m pip install -q --upgrade pip >/dev/null
if [ "${1:-}" = "--test" ]; then
  python -m pip install -q -e '.[test]'
  if command -v npm >/dev/null 2>&1 && [ ! -d tests/js/node_modules/gltf-validator ]; then
    (cd tests/js && npm install --no-audit --no-fund --silent) || echo "warning: npm install of gltf-validator failed" >&2
  fi
  if ! command -v chromium >/dev/null 2>&1 && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
      || echo "warning: could not install chromium; browser tests will skip" >&2
  fi
else
  python -m pip install -q -e .
fi
