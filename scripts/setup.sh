#!/usr/bin/env bash
# Create .venv and install meshtool. With --test also the test tools: pytest, hypothesis,
# moderngl, dask.distributed, the npm readers of tests/js (Khronos glTF-Validator, three.js,
# gltf-transform), Blender's bpy (in .venv-blender), Debian's chromium (for the report
# screenshot test) and, where no OpenGL 4.3 EGL context can be created, Debian's Mesa EGL
# packages (the GL renderer's tests then run on llvmpipe, on the CPU). System packages only as
# root with apt-get, best-effort: a failure is a warning and those tests skip with their reason.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then "$PY" -m venv .venv; fi
. .venv/bin/activate
python -m pip install -q --upgrade pip >/dev/null
if [ "${1:-}" = "--test" ]; then
  python -m pip install -q -e '.[test]'
  # npm: every package of tests/js/package.json at its pinned version (validator, three.js,
  # gltf-transform and its CLI, meshoptimizer, gltfpack: the readers and the downstream tools of
  # scripts/survival.py); reinstalled from package-lock.json when one is missing.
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
# compile the kernels of bake, lod, report and render into numba's cache now, not on a first
# command (docs/numerics.md, "Cold start"); best-effort
python -m meshtool warmup -q || echo "warning: meshtool warmup failed; the first commands will compile" >&2
