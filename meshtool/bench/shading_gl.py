"""The same per-fragment methods as GLSL shaders, timed through OpenGL (moderngl, EGL).

Optional: needs ``moderngl`` and an EGL driver. On a machine with a GPU (NVIDIA / AMD EGL)
this measures the GPU; without one, Mesa's llvmpipe runs the shaders on the CPU (a software
rasterizer: the figures then say nothing about GPUs, only that the shaders agree).

The mesh is drawn unwelded (three vertices per face, the corner normals as the smooth
``normal`` attribute, so the hardware interpolates them perspective-correctly), into a
1-channel float32 framebuffer with a depth buffer, both windings drawn. The fragment shader
applies one method and writes ``max(N.L, 0)`` (diffuse, one directional light). The slerp
shader also gets the three corner normals (flat) and the barycentrics. Timing: a
``GL_TIME_ELAPSED`` query around ``draws`` draws, in interleaved rounds over the methods;
``ns per pixel`` = time / (draws x covered pixels); the depth buffer is laid down first by a
depth-only pass so that each covered pixel is shaded once per draw (``depth_func = "<="``).

``draws``: the same timing of the reference renderer's own programs
(:class:`meshtool.render.gl.GLDrawing`, ``glsl/phong.frag`` with one directional light, no
ambient, kd = 1): every face with the normalizing program (``exact``), with the skipping one
(``none``), the flags as two draws with two programs (``split``, what a renderer does with the
split glTF layout) and as one draw reading a bit per triangle (``per-face``); with ``tiers``
also the tier classes as one draw per class with its own program (``tiered``) and as one draw
reading the class per triangle (``tiered-per-face``). On a GPU machine this is the GPU
measurement of the adaptive and tiered methods.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from ..errors import ResourceError
from ..render.gl import gl_available  # re-exported: one test of the context

__all__ = ["gl_available", "gl_measure", "FRAGMENT_METHODS", "fragment_source", "device_info",
           "summarize", "main"]

#: GLSL body of each method: from ``vec3 n`` (interpolated) to ``vec3 m`` (shading normal).
FRAGMENT_METHODS = {
    "exact": "vec3 m = n / sqrt(dot(n, n));",
    "rsqrt": "vec3 m = n * inversesqrt(dot(n, n));",
    "taylor": "float d = dot(n, n) - 1.0; vec3 m = n * (1.0 - d * 0.5 + 0.375 * (d * d));",
    "newton": "vec3 m = n * ((3.0 - dot(n, n)) * 0.5);",
    "none": "vec3 m = n;",
    "slerp": "vec3 a = slerp(c0, c1, (b.x + b.y) > 0.0 ? b.y / (b.x + b.y) : 0.0);\n"
             "    vec3 m = (b.x + b.y) > 0.0 ? slerp(a, c2, b.z) : c2;",
    "adaptive": "vec3 m = flag > 0.5 ? n / sqrt(dot(n, n)) : n;",
}

VERTEX = """
#version 330
uniform mat4 mvp;
in vec3 in_pos; in vec3 in_normal; in vec3 in_bary; in vec3 in_c0; in vec3 in_c1; in vec3 in_c2;
in float in_flag;
out vec3 n_v; out vec3 b_v; flat out vec3 c0_v; flat out vec3 c1_v; flat out vec3 c2_v;
flat out float flag_v;
void main() {
    gl_Position = mvp * vec4(in_pos, 1.0);
    n_v = in_normal; b_v = in_bary; c0_v = in_c0; c1_v = in_c1; c2_v = in_c2; flag_v = in_flag;
}
"""

FRAGMENT = """
#version 330
uniform vec3 light;
in vec3 n_v; in vec3 b_v; flat in vec3 c0_v; flat in vec3 c1_v; flat in vec3 c2_v;
flat in float flag_v;
out float result;
vec3 slerp(vec3 a, vec3 b, float t) {
    float th = 2.0 * atan(length(a - b), length(a + b));
    float s = sin(th);
    if (s < 1e-6) return (1.0 - t) * a + t * b;
    return (sin((1.0 - t) * th) * a + sin(t * th) * b) / s;
}
void main() {
    vec3 n = n_v; vec3 b = b_v; vec3 c0 = c0_v; vec3 c1 = c1_v; vec3 c2 = c2_v;
    float flag = flag_v;
    METHOD
    result = max(dot(m, light), 0.0);
}
"""


def fragment_source(method: str) -> str:
    """The fragment shader of one method (GLSL 3.30)."""
    return FRAGMENT.replace("METHOD", FRAGMENT_METHODS[method])


def gl_measure(mesh, *, flags=None, size=(512, 512), methods=tuple(FRAGMENT_METHODS),
               draws: int = 10, rounds: int = 5, light=None, tiers=None) -> dict:
    """Time and read back each method's shader on ``mesh``; returns a record (see module doc).

    Returns
    -------
    dict with ``renderer``, ``covered_pixels``, and per method ``ns_per_pixel`` (median, min
    over rounds), ``overhead_ns`` (minus ``none``), ``diffuse`` error against ``exact`` (max,
    mean relative over pixels whose exact value is at least 0.5 / 255), and ``image`` (the
    (H, W) float32 result, not JSON); ``draws``: the reference renderer's programs (module
    doc), ``tiered`` and ``tiered-per-face`` with ``tiers`` (a
    :class:`meshtool.render.tiers.FaceTiers`).
    """
    import moderngl

    from ..render.camera import _bounding_sphere, fit_camera
    from ..render.gl import create_context, view_projection
    from ..scene import DEFAULT_SCENE

    w, h = size
    cam = fit_camera(mesh.vertices, size=size)
    mvp = view_projection(cam, size, _bounding_sphere(mesh.vertices))
    if light is None:
        light = -np.asarray(DEFAULT_SCENE.lights[0].direction, dtype=np.float64)
    light = np.asarray(light, np.float64) / np.linalg.norm(light)
    f = mesh.faces
    n_faces = len(f)
    cn = np.asarray(mesh.corner_normals, np.float32)
    pos = np.asarray(mesh.vertices, np.float32)[f].reshape(-1, 3)
    nrm = cn.reshape(-1, 3)
    bary = np.tile(np.eye(3, dtype=np.float32), (n_faces, 1))
    corners = [np.repeat(cn[:, k], 3, axis=0) for k in range(3)]
    fl = np.ones(n_faces, np.float32) if flags is None else np.asarray(flags, np.float32)
    flag = np.repeat(fl, 3)[:, None]
    vdata = np.hstack([pos, nrm, bary, *corners, flag]).astype(np.float32)

    ctx = create_context()
    try:
        renderer = str(ctx.info.get("GL_RENDERER"))
        vbo = ctx.buffer(vdata.tobytes())
        color = ctx.renderbuffer((w, h), components=1, dtype="f4")
        depth = ctx.depth_renderbuffer((w, h))
        fbo = ctx.framebuffer(color_attachments=[color], depth_attachment=depth)
        fbo.use()
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE)
        layout = "3f 3f 3f 3f 3f 3f 1f"
        names = ["in_pos", "in_normal", "in_bary", "in_c0", "in_c1", "in_c2", "in_flag"]
        progs, vaos = {}, {}
        for m in ("none",) + tuple(x for x in methods if x != "none"):
            prog = ctx.program(vertex_shader=VERTEX, fragment_shader=fragment_source(m))
            prog["mvp"].write(mvp.T.astype("f4").tobytes())
            prog["light"].value = tuple(float(x) for x in light)
            progs[m] = prog
            vaos[m] = ctx.vertex_array(prog, [(vbo, layout, *names)], skip_errors=True)
        # depth pre-pass, then shade with depth_func <= (each pixel shaded once per draw)
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.depth_func = "<"
        vaos["none"].render(moderngl.TRIANGLES)
        ctx.depth_func = "<="
        images = {}
        for m, vao in vaos.items():
            vao.render(moderngl.TRIANGLES)
            ctx.finish()
            images[m] = np.frombuffer(fbo.read(components=1, dtype="f4"),
                                      dtype=np.float32).reshape(h, w)[::-1].copy()
        depth_img = np.frombuffer(fbo.read(attachment=-1, components=1, dtype="f4"), np.float32)
        covered = int(np.count_nonzero(depth_img < 1.0))
        times = {m: [] for m in vaos}
        order = list(vaos)
        for r in range(rounds):
            k = r % len(order)
            for m in order[k:] + order[:k]:
                q = ctx.query(time=True)
                with q:
                    for _ in range(draws):
                        vaos[m].render(moderngl.TRIANGLES)
                ctx.finish()
                times[m].append(q.elapsed / max(draws * covered, 1))
        for vao in vaos.values():
            vao.release()
        fbo.release()
        draw_times, draw_calls, draw_images = _time_draws(ctx, mesh, fl, cam, size, light,
                                                          draws, rounds, covered, tiers)
    finally:
        ctx.release()
    ref = images["exact"].astype(np.float64) if "exact" in images else None
    out = {"renderer": renderer, "size": [w, h], "faces": int(n_faces),
           "covered_pixels": covered, "draws": draws, "rounds": rounds, "methods": {}}
    base = np.asarray(times["none"])
    for m in vaos:
        t = np.asarray(times[m])
        entry = {"ns_per_pixel": {"median": float(np.median(t)), "min": float(t.min())},
                 "overhead_ns": float(np.median(t - base)), "image": images[m]}
        if ref is not None:
            vis = ref >= 0.5 / 255
            e = np.abs(images[m][vis] - ref[vis]) / ref[vis]
            entry["diffuse"] = {"max": float(e.max()) if e.size else 0.0,
                                "mean": float(e.mean()) if e.size else 0.0}
        out["methods"][m] = entry
    base = np.asarray(draw_times["none"])
    out["draws"] = {}
    for v, t in draw_times.items():
        t = np.asarray(t)
        entry = {"ns_per_pixel": {"median": float(np.median(t)), "min": float(t.min())},
                 "overhead_ns": float(np.median(t - base)), "draw_calls": draw_calls[v]}
        ex = draw_images["exact"].astype(np.float64)
        vis = ex >= 0.5 / 255
        e = np.abs(draw_images[v][vis] - ex[vis]) / ex[vis]
        entry["diffuse"] = {"max": float(e.max()) if e.size else 0.0,
                            "mean": float(e.mean()) if e.size else 0.0}
        out["draws"][v] = entry
    return out


def _time_draws(ctx, mesh, flags, cam, size, light, draws, rounds, covered, tiers=None):
    """ns per covered pixel of the reference renderer's programs (module doc, ``draws``)."""
    from ..render.gl import GLDrawing, asset_from_mesh
    from ..scene import DirectionalLight, Material, Scene

    scene = Scene(lights=(DirectionalLight(direction=-np.asarray(light)),), ambient=0.0,
                  default_material=Material(kd=1.0))
    asset = asset_from_mesh(mesh, np.asarray(flags) > 0.5, scene=scene)
    kinds = {"none": (asset, {"force": False}), "exact": (asset, {"force": True}),
             "split": (asset, {}), "per-face": (asset, {"variant": "per-face"})}
    if tiers is not None:
        tiered = asset_from_mesh(mesh, None, scene=scene, tiers=tiers)
        kinds["tiered"] = (tiered, {})
        kinds["tiered-per-face"] = (tiered, {"variant": "per-face"})
    views = {v: GLDrawing(a, scene=scene, camera=cam, size=size, ctx=ctx, **kw)
             for v, (a, kw) in kinds.items()}
    try:
        calls, images = {}, {}
        for v, g in views.items():          # depth pre-pass, then each pixel shaded once
            g.clear()
            calls[v] = g.draw()
            images[v] = g.read()[0]
        times = {v: [] for v in views}
        order = list(views)
        for r in range(rounds):
            k = r % len(order)
            for v in order[k:] + order[:k]:
                g = views[v]
                g.clear()
                g.draw()
                ctx.depth_func = "<="
                q = ctx.query(time=True)
                with q:
                    for _ in range(draws):
                        g.draw()
                ctx.finish()
                times[v].append(q.elapsed / max(draws * covered, 1))
    finally:
        for g in views.values():
            g.release()
    return times, calls, images


# --------------------------------------------------------------- scripts/gpu_bench.sh's Python
def device_info() -> dict:
    """What the EGL context reports: ``renderer``, ``vendor``, ``version`` (GL strings) and
    ``gpu`` (False for Mesa's software rasterizers llvmpipe / softpipe / lavapipe).

    Raises
    ------
    ResourceError
        No moderngl, or no EGL context (:func:`meshtool.render.gl.create_context`).
    """
    from ..render.gl import create_context

    ctx = create_context()
    try:
        info = {k: str(ctx.info.get(f"GL_{k.upper()}")) for k in ("renderer", "vendor", "version")}
    finally:
        ctx.release()
    software = ("llvmpipe", "softpipe", "lavapipe", "swrast")
    info["gpu"] = not any(s in info["renderer"].lower() for s in software)
    return info


#: The renders of gpu_bench.sh (``OUT/render/NAME.json`` of ``meshtool render --backend gl
#: --compare``): methods exact and none, adaptive with the split and the per-face variant.
RENDERS = ("exact", "none", "adaptive-split", "adaptive-per-face")


def summarize(out_dir) -> dict:
    """``OUT/gpu_bench.json``: the figures of a :file:`scripts/gpu_bench.sh` run in one record.

    Reads ``OUT/device.json``, ``OUT/bench/shading_gl.json`` (``meshtool bench shading --gl``)
    and ``OUT/render/*.json`` (``meshtool render --backend gl --compare``). Per measured set:
    ns per covered pixel (min over rounds) of the reference renderer's programs (``draws``:
    every face normalizing = ``exact``, every face skipping = ``none``, the flags as two draws
    = ``adaptive_split`` or one draw with a bit per triangle = ``adaptive_per_face``) and of the
    benchmark's one-program shaders (``shader_*``), the faces skipping, and the max diffuse
    error against exact.
    """
    out = Path(out_dir)
    device = json.loads((out / "device.json").read_text())
    gl = json.loads((out / "bench" / "shading_gl.json").read_text())
    sets = []
    for s in gl.get("sets") or []:
        d, m = s.get("draws") or {}, s["methods"]
        entry = {"name": s["name"], "faces": s["faces"], "covered_pixels": s["covered_pixels"],
                 "adaptive_threshold": s.get("adaptive_threshold"),
                 "skip_rate_faces": s.get("adaptive_skip_rate_faces"), "ns_per_pixel": {},
                 "diffuse_max": {}}
        for key, rec in (("exact", d.get("exact")), ("none", d.get("none")),
                         ("adaptive_split", d.get("split")),
                         ("adaptive_per_face", d.get("per-face")),
                         *((f"shader_{k}", v) for k, v in m.items())):
            if rec is not None:
                entry["ns_per_pixel"][key] = rec["ns_per_pixel"]["min"]
                entry["diffuse_max"][key] = (rec.get("diffuse") or {}).get("max")
        sets.append(entry)
    renders = {}
    for name in RENDERS:
        p = out / "render" / f"{name}.json"
        if p.is_file():
            r = json.loads(p.read_text())
            renders[name] = {"gl_renderer": r.get("gl_renderer"), "draw_calls": r.get("draw_calls"),
                             "metrics": r.get("metrics")}
    return {"schema": "meshtool-gpu-bench/1", "device": device,
            "measures": "GPU" if device.get("gpu") else
            "no GPU: Mesa's software rasterizer on the CPU (the timings say nothing about GPUs)",
            "gl_renderer_of_benchmark": gl.get("renderer"), "sets": sets, "renders": renders,
            "files": {"benchmark": "bench/shading_gl.json", "renders": "render/"}}


def main(argv=None) -> int:
    """``python -m meshtool.bench.shading_gl device [FILE]`` (print / write the GL device,
    exit 1 without an EGL context) or ``summarize OUT`` (write ``OUT/gpu_bench.json``)."""
    ap = argparse.ArgumentParser(prog="python -m meshtool.bench.shading_gl",
                                 description="The Python steps of scripts/gpu_bench.sh.")
    sub = ap.add_subparsers(dest="step", required=True)
    dev = sub.add_parser("device", help="the GL device of an EGL context, as JSON")
    dev.add_argument("file", nargs="?", help="also write it there")
    summ = sub.add_parser("summarize", help="OUT/gpu_bench.json from the run's outputs")
    summ.add_argument("out")
    a = ap.parse_args(argv)
    if a.step == "device":
        try:
            info = device_info()
        except ResourceError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
        text = json.dumps(info, indent=1)
        if a.file:
            Path(a.file).write_text(text + "\n")
        print(text)
        return 0
    res = summarize(a.out)
    path = Path(a.out) / "gpu_bench.json"
    path.write_text(json.dumps(res, indent=1) + "\n")
    for s in res["sets"]:
        ns = s["ns_per_pixel"]
        print(f"{s['name']}: {s['covered_pixels']} px, skip {100 * (s['skip_rate_faces'] or 0):.0f} %"
              " of faces; ns per pixel " + ", ".join(f"{k} {v:.3g}" for k, v in ns.items()
                                                     if not k.startswith("shader_")))
    print(f"wrote {path} ({res['measures']})")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
