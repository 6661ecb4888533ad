#!/usr/bin/env bash
# Create .venv and install meshtool. With --test also the test tools: pytest, hypothesis,
# moderngl, the Khronos glTF-Validator (npm), Debian's chromium (for the report screenshot
# test) and, where no OpenGL 4.3 EGL context can be created, Debian's Mesa EGL packages (the
# GL renderer's tests then run on llvmpipe, on the CPU). System packages only as root with
# apt-get, best-effort: a failure is a warning and those tests skip with their reason.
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
  apt_ok=0
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then apt_ok=1; fi
  apt_updated=0
  apt_install() {  # apt_install WHAT PACKAGE...: best-effort, one apt-get update per run
    local what=$1; shift
    if [ "$apt_updated" = 0 ]; then apt-get update -qq || true; apt_updated=1; fi
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null \
      || echo "warning: could not install $*; $what tests will skip" >&2
  }
  if ! command -v chromium >/dev/null 2>&1 && [ "$apt_ok" = 1 ]; then
    apt_install browser chromium
  fi
  gl_check='import sys; from meshtool.render.gl import gl_available; sys.exit(gl_available() is None)'
  if ! python -c "$gl_check" 2>/dev/null; then
    if [ "$apt_ok" = 1 ]; then
      apt_install "OpenGL (EGL)" libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1
      python -c "$gl_check" 2>/dev/null \
        || echo "warning: still no OpenGL 4.3 EGL context; GL renderer tests will skip" >&2
    else
      echo "warning: no OpenGL 4.3 EGL context (not root with apt-get: install Mesa's EGL," \
           "e.g. libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1); GL renderer tests will skip" >&2
    fi
  fi
else
  python -m pip install -q -e .
fi
