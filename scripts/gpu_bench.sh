#!/usr/bin/env bash
# The GPU measurement of adaptive normalization, ready to run on a machine with a GPU:
#
#   bash scripts/gpu_bench.sh [OUT] [--quick] [--size WxH]       # OUT defaults to out/gpu
#
# OUT is relative to the current folder; the steps run in the repository.
# 1. Python: $MESHTOOL_PYTHON if set, else .venv (made by scripts/setup.sh when it cannot
#    import meshtool and moderngl; moderngl comes from meshtool's [gl] extra, through pip).
# 2. EGL: NVIDIA's driver where its glvnd vendor file is installed, else Mesa (llvmpipe, a
#    software rasterizer on the CPU: the script says so, and its timings say nothing about
#    GPUs). The device string GL reports is printed and written to OUT/device.json.
# 3. `meshtool bench shading --gl --out OUT/bench`: per-fragment cost and error of each method
#    on the CPU and as GLSL shaders, and the GL reference renderer's own programs (exact, none,
#    the split layout's two draws, the per-face bit buffer): OUT/bench/shading_gl.json.
# 4. The GL renderer on data/default.ply baked to a split GLB: `meshtool render --backend gl
#    --compare`, methods exact, none, adaptive (split and per-face): OUT/render/*.json, *.png.
# 5. OUT/gpu_bench.json: the device and every figure above in one record (ns per covered pixel
#    of exact, none and adaptive per mesh; docs/shading.md, "On a GPU").
# Every step runs under a timeout; the exit code is the first failing step's.
set -euo pipefail
REPO=$(cd "$(dirname "$0")/.." && pwd)

OUT=$REPO/out/gpu
QUICK=0
SIZE=512x512
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) QUICK=1 ;;
    --size) SIZE=${2:?--size needs WxH}; shift ;;
    -h|--help) sed -n '2,20p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    -*) echo "gpu_bench.sh: unknown option $1" >&2; exit 2 ;;
    *) OUT=$1 ;;
  esac
  shift
done
if [ "$QUICK" = 1 ]; then SIZE=64x64; fi
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)                 # relative to where the script was called from
cd "$REPO"

run() {  # run SECONDS WHAT COMMAND...: one step under a timeout, its failure named
  local limit=$1 what=$2; shift 2
  echo "== $what" >&2
  if ! timeout --kill-after=10 "$limit" "$@"; then
    echo "gpu_bench.sh: $what failed or took more than $limit s" >&2
    return 1
  fi
}

PY=${MESHTOOL_PYTHON:-.venv/bin/python}
if ! "$PY" -c 'import meshtool, moderngl' >/dev/null 2>&1; then
  if [ -n "${MESHTOOL_PYTHON:-}" ]; then
    echo "gpu_bench.sh: $PY cannot import meshtool and moderngl" >&2
    exit 1
  fi
  run 1800 "setup (.venv)" bash scripts/setup.sh
  run 600 "pip install moderngl" .venv/bin/python -m pip install -q -e '.[gl]'
fi
mkdir -p "$OUT/bench" "$OUT/render"

# EGL vendor: glvnd reads the files named in __EGL_VENDOR_LIBRARY_FILENAMES, in order
nvidia=""
for d in /usr/share/glvnd/egl_vendor.d /etc/glvnd/egl_vendor.d; do
  if [ -f "$d/10_nvidia.json" ]; then nvidia=$d/10_nvidia.json; break; fi
done
device() { timeout --kill-after=10 120 "$PY" -m meshtool.bench.shading_gl device "$OUT/device.json"; }
if [ -n "${__EGL_VENDOR_LIBRARY_FILENAMES:-}" ]; then
  echo "EGL vendor files given: $__EGL_VENDOR_LIBRARY_FILENAMES" >&2
elif [ -n "$nvidia" ]; then
  export __EGL_VENDOR_LIBRARY_FILENAMES=$nvidia
fi
if ! device >/dev/null 2>&1 || ! grep -q '"gpu": true' "$OUT/device.json" 2>/dev/null; then
  if [ -n "$nvidia" ] || command -v nvidia-smi >/dev/null 2>&1; then
    echo "NVIDIA GPU or driver present, but no NVIDIA EGL context (in a container, the driver's" \
         "graphics capability: NVIDIA_DRIVER_CAPABILITIES=graphics,compute,utility)" >&2
  fi
  unset __EGL_VENDOR_LIBRARY_FILENAMES
  for d in /usr/share/glvnd/egl_vendor.d /etc/glvnd/egl_vendor.d; do
    if [ -f "$d/50_mesa.json" ]; then export __EGL_VENDOR_LIBRARY_FILENAMES=$d/50_mesa.json; break; fi
  done
  if ! device >/dev/null; then
    echo "gpu_bench.sh: no EGL context at all (install Mesa's EGL: libegl1 libegl-mesa0" \
         "libgl1-mesa-dri libgbm1, or the NVIDIA driver with its EGL library)" >&2
    exit 1
  fi
fi
renderer=$("$PY" -c 'import json, sys; d = json.load(open(sys.argv[1])); print(" | ".join([d["renderer"], d["vendor"], d["version"]]))' "$OUT/device.json")
echo "GL device: $renderer"
if ! grep -q '"gpu": true' "$OUT/device.json"; then
  echo "NOT A GPU: Mesa's software rasterizer runs the shaders on the CPU; these timings say" \
       "nothing about GPUs" >&2
fi

# icospheres (3, 5, 7; --quick: 2, 3), the shared meshes where ../shared is, and the bundled
# default.ply (its flags at 0.005 skip part of the faces: a mixed case)
if [ "$QUICK" = 1 ]; then
  run 900 "meshtool bench shading --gl (quick)" "$PY" -m meshtool bench shading --gl --quick \
      --mesh data/default.ply --out "$OUT/bench"
else
  run 3600 "meshtool bench shading --gl" "$PY" -m meshtool bench shading --gl --size "$SIZE" \
      --mesh data/default.ply --out "$OUT/bench"
fi
rm -rf "$OUT/baked"
run 600 "bake data/default.ply to a split GLB" "$PY" -m meshtool bake data/default.ply \
    -o "$OUT/baked" --format glb --gltf-layout split -q
glb=$(find "$OUT/baked" -name '*.glb' | head -n 1)
for name in exact none adaptive-split adaptive-per-face; do
  case "$name" in
    exact) args=(--method exact) ;;
    none) args=(--method none) ;;
    adaptive-split) args=(--method adaptive --gl-variant split) ;;
    adaptive-per-face) args=(--method adaptive --gl-variant per-face) ;;
  esac
  run 600 "meshtool render --backend gl ($name)" "$PY" -m meshtool render "$glb" \
      -o "$OUT/render/$name.png" --backend gl --compare --size "$SIZE" "${args[@]}"
done
run 300 "summary" "$PY" -m meshtool.bench.shading_gl summarize "$OUT"
