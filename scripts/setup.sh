#!/usr/bin/env bash
# Create .venv and install meshtool. With --test also the test tools: pytest, hypothesis,
# the npm readers of tests/js (Khronos glTF-Validator, three.js, gltf-transform), Blender's bpy
# (in .venv-blender) and Debian's chromium (for the report screenshot test).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then "$PY" -m venv .venv; fi
. .venv/bin/activate
python -m pip install -q --upgrade pip >/dev/null
if [ "${1:-}" = "--test" ]; then
  python -m pip install -q -e '.[test]'
  # npm: every package of tests/js/package.json at its pinned version (validator, three.js,
  # gltf-transform, meshoptimizer); reinstalled from package-lock.json when one is missing.
  if command -v npm >/dev/null 2>&1 && ! (cd tests/js && node -e '
      const deps = require("./package.json").dependencies;
      for (const [name, version] of Object.entries(deps)) {
        let got;
        try { got = require("./node_modules/" + name + "/package.json").version; } catch { process.exit(1); }
        if (got !== version) process.exit(1);
      }' 2>/dev/null); then
    (cd tests/js && npm ci --no-audit --no-fund --silent) || echo "warning: npm install of tests/js packages failed" >&2
  fi
  # Blender as a Python module (optional reader check, tests/test_integration_readers.py): a
  # separate venv, because bpy 5.0.1 pins numpy<2, and it is built for Python 3.11 only (pip
  # offers no newer bpy for 3.11). About 15 s here (a 374 MB wheel, 821 MB installed).
  # MESHTOOL_NO_BLENDER=1 leaves it out; the Blender test then skips.
  if [ -z "${MESHTOOL_NO_BLENDER:-}" ] \
      && ! .venv-blender/bin/python -c 'import bpy' >/dev/null 2>&1 \
      && "$PY" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
    rm -rf .venv-blender
    ("$PY" -m venv .venv-blender && .venv-blender/bin/python -m pip install -q bpy==5.0.1) \
      || { rm -rf .venv-blender; echo "warning: could not install bpy; the Blender check will skip" >&2; }
  fi
  if ! command -v chromium >/dev/null 2>&1 && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
      || echo "warning: could not install chromium; browser tests will skip" >&2
  fi
else
  python -m pip install -q -e .
fi
