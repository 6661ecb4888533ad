"""Accuracy against time of each per-fragment normalization method (``meshtool bench shading``).

For each mesh (generated unit spheres at several subdivision levels and real meshes of the
shared set) the renderer rasterizes one view; every covered pixel becomes a fragment with
its face's corner normals and perspective-correct barycentrics. On those fragments:

- time: ns per fragment of interpolate + normalize (method) + diffuse ``max(N.L, 0)``,
  single-threaded, with the data in cache (blocks of 2048 fragments, each shaded 4 times in a
  row; a GPU has these values in registers), and, as ``streamed``, in one pass over the
  fragments from memory; all methods timed in interleaved rounds (each round runs every method once,
  in a rotated order), so drifts of the machine hit every method alike; median and the
  spread (min, max, interquartile range) over the rounds; ``overhead`` is the paired median of
  (method - none) per round, the cost of the normalization itself; ``best`` sums, over chunks
  of 16384 fragments, the fastest of the rounds for that chunk (robust on a shared machine);
- error: relative intensity error against ``exact`` of the diffuse term and of the specular
  term ``max(N.H, 0)^n`` for n = 8, 32, 128 (one fixed half vector between the light and the
  default view direction), over the fragments where the exact term is visible (at least half
  an 8-bit level, 0.5 / 255): max and mean;
- adaptive (exact on faces with normalize = 1, none elsewhere) at each threshold, with its
  skip rate (fraction of fragments and of faces that skip);
- tiered (issue 16: per face the cheapest of none, newton, taylor, exact whose proven error
  over the face is within the threshold, :func:`meshtool.kernels.tiers.face_tier` of the
  exact bound) at each threshold, with its class shares (faces and fragments), the largest
  proven error of a shaded face, and ``batched_model_ns``: the cost if each class were drawn
  as its own batch, as a GPU draws the split layout (the class shares of the fragments times
  each method's best ns per fragment; for ``adaptive`` the same model of its two classes).
  The timed ``tiered`` loop branches per fragment on the class, as ``adaptive`` branches on
  the flag.

Writes ``shading.json``, ``shading.md`` (the table) and ``shading.png`` (error against time,
log axes, Pareto front) into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

# the figure is drawn by the report layer (report never imports bench)
from ..report.plots import pareto
from ..report.plots import shading_error_time_figure as figure

__all__ = ["main", "measure", "format_table", "tier_table", "plot", "figure", "sphere_mesh",
           "DEFAULT_SHARED", "DEFAULT_TIERS"]

TIMED = ("exact", "rsqrt", "taylor", "newton", "slerp", "none")
#: The classes of ``tiered`` (:data:`meshtool.kernels.tiers.DEFAULT_METHODS`).
DEFAULT_TIERS = ("none", "newton", "taylor", "exact")
SHININESS = (8, 32, 128)
VISIBLE = 0.5 / 255
DEFAULT_SHARED = ("obj/common-3d-test-models/spot.obj", "obj/odedstein/nefertiti-lowres.obj",
                  "obj/odedstein/koala.obj")
SHARED_DIR = Path(os.environ.get("MESHTOOL_SHARED_MESHES",
                                 Path(__file__).resolve().parents[2].parent / "shared" / "data" / "meshes"))


def sphere_mesh(level: int):
    """Icosphere (trimesh) of a subdivision level with exact unit normals (= positions)."""
    import trimesh
    from ..mesh import Mesh

    s = trimesh.creation.icosphere(subdivisions=int(level))
    v = np.asarray(s.vertices, dtype=np.float64)
    f = np.asarray(s.faces, dtype=np.int64)
    vn = v / np.linalg.norm(v, axis=1, keepdims=True)
    return Mesh(vertices=v, faces=f, corner_normals=vn[f], vertex_normals=vn,
                normals_source="analytic", face_degenerate=np.zeros(len(f), bool),
                path=f"icosphere-{level}")


def _stats(values):
    a = np.asarray(values, dtype=np.float64)
    q1, med, q3 = np.percentile(a, [25, 50, 75])
    return {"median": float(med), "min": float(a.min()), "max": float(a.max()),
            "iqr": float(q3 - q1)}


def _rel_errors(value, ref):
    vis = ref >= VISIBLE
    if not vis.any():
        return {"max": 0.0, "mean": 0.0, "n": 0}
    e = np.abs(value[vis] - ref[vis]) / ref[vis]
    return {"max": float(e.max()), "mean": float(e.mean()), "n": int(vis.sum())}


def _fragments_of(mesh, size):
    from ..render.core import rasterize_mesh
    from ..render.fragments import gather_fragments

    face_id, bary, _, _, _ = rasterize_mesh(mesh, size=size, dtype=np.float32)
    return gather_fragments(face_id, bary, mesh.corner_normals, np.float32)


BLOCK = 2048   # fragments per block: 2048 x 52 bytes fits in L2
INNER = 4      # times each block is shaded in a row
CHUNK = 16384  # fragments per timed call: the best time of each chunk over the rounds is kept


def _measure_set(name, faces_f, cnf, bary, face_flags_by_t, n_faces, light, half, repeats,
                 face_tiers_by_t=None):
    from ..render.fragments import fragment_diffuse, fragment_normals
    from ..render.shade import tier_codes

    n = len(cnf)
    no_flags = np.zeros(n, dtype=bool)
    no_codes = np.zeros(n, dtype=np.int8)
    runs = [(m, m, no_flags, no_codes) for m in TIMED]
    for t, fflags in face_flags_by_t.items():
        runs.append((f"adaptive@{t:g}", "adaptive", np.ascontiguousarray(fflags[faces_f]),
                     no_codes))
    for t, (ft, _) in (face_tiers_by_t or {}).items():
        codes = np.ascontiguousarray(tier_codes(ft.tier, ft.methods)[faces_f])
        runs.append((f"tiered@{t:g}", "tiered", no_flags, codes))
    outs = {label: np.empty(n, np.float32) for label, *_ in runs}
    for label, meth, fl, cd in runs:         # warm-up (and first compile)
        fragment_diffuse(meth, cnf, bary, fl, light, outs[label], block=BLOCK, inner=1, codes=cd)
    times = {label: [] for label, *_ in runs}
    stream = {label: [] for label, *_ in runs}
    chunks = [(lo, min(lo + CHUNK, n)) for lo in range(0, n, CHUNK)]
    chunk_ns = {label: np.zeros((repeats, len(chunks))) for label, *_ in runs}
    for r in range(repeats):
        k = r % len(runs)
        for label, meth, fl, cd in runs[k:] + runs[:k]:
            o = outs[label]
            for c, (lo, hi) in enumerate(chunks):
                t0 = time.perf_counter_ns()
                fragment_diffuse(meth, cnf[lo:hi], bary[lo:hi], fl[lo:hi], light, o[lo:hi],
                                 block=BLOCK, inner=INNER, codes=cd[lo:hi])
                chunk_ns[label][r, c] = time.perf_counter_ns() - t0
            t1 = time.perf_counter_ns()
            fragment_diffuse(meth, cnf, bary, fl, light, o, codes=cd)
            t2 = time.perf_counter_ns()
            times[label].append(chunk_ns[label][r].sum() / max(n * INNER, 1))
            stream[label].append((t2 - t1) / max(n, 1))
    best = {label: float(v.min(axis=0).sum() / max(n * INNER, 1)) for label, v in chunk_ns.items()}
    ref_d = outs["exact"].astype(np.float64)
    normals = {}
    res = {"name": name, "n_fragments": int(n), "n_faces": int(n_faces),
           "fragments_per_face": float(n / max(n_faces, 1)), "methods": {}}
    ref_n = fragment_normals("exact", cnf, bary, no_flags).astype(np.float64)
    ref_s = np.maximum(ref_n @ half, 0.0)
    base = np.asarray(times["none"])
    for label, meth, fl, cd in runs:
        nn = fragment_normals(meth, cnf, bary, fl, codes=cd).astype(np.float64)
        normals[label] = nn
        s = np.maximum(nn @ half, 0.0)
        entry = {
            "ns_per_fragment": _stats(times[label]),
            "ns_per_fragment_best": best[label],
            "overhead_best_ns": best[label] - best["none"],
            "ns_per_fragment_streaming": _stats(stream[label]),
            "overhead_ns": float(np.median(np.asarray(times[label]) - base)),
            "diffuse": _rel_errors(outs[label].astype(np.float64), ref_d),
            "specular": {str(sh): _rel_errors(s ** sh, ref_s ** sh) for sh in SHININESS},
        }
        if meth == "adaptive":
            t = float(label.split("@")[1])
            ff = face_flags_by_t[t]
            entry["threshold"] = t
            entry["skip_rate_fragments"] = float(np.mean(~fl)) if n else 0.0
            entry["skip_rate_faces"] = float(np.mean(~ff)) if len(ff) else 0.0
            skip = entry["skip_rate_fragments"]
            entry["batched_model_ns"] = float(skip * best["none"] + (1 - skip) * best["exact"])
            entry["batched_model_overhead_ns"] = entry["batched_model_ns"] - best["none"]
        if meth == "tiered":
            t = float(label.split("@")[1])
            ft, proven = face_tiers_by_t[t]
            frag = ft.shares(faces_f)
            entry["threshold"] = t
            entry["tier_methods"] = list(ft.methods)
            entry["tier_shares_faces"] = ft.shares()
            entry["tier_shares_fragments"] = frag
            entry["skip_rate_fragments"] = frag.get("none", 0.0)
            entry["proven_error_max"] = float(proven[faces_f].max()) if n else 0.0
            entry["batched_model_ns"] = float(sum(share * best[m] for m, share in frag.items()))
            entry["batched_model_overhead_ns"] = entry["batched_model_ns"] - best["none"]
        res["methods"][label] = entry
    lin = np.einsum("ik,ikx->ix", bary.astype(np.float64), cnf.astype(np.float64))
    x = np.einsum("ix,ix->i", lin, lin)
    res["length_shortfall"] = {"max": float(1 - np.sqrt(x.min())) if n else 0.0,
                               "mean": float(np.mean(1 - np.sqrt(x))) if n else 0.0}
    return res


def _face_tiers(crit, mesh, t, methods):
    """(FaceTiers, proven error per face) of the bench at threshold ``t``."""
    from ..kernels.tiers import face_tier
    from ..render.tiers import FaceTiers, proven_error

    ft = FaceTiers(tier=face_tier(np.asarray(crit.bound, np.float64), budget=t, methods=methods,
                                  excess=np.asarray(crit.excess, np.float64),
                                  face_degenerate=mesh.face_degenerate), methods=methods)
    return ft, proven_error(ft, crit.bound, crit.excess)


def measure(meshes, *, size=(512, 512), repeats: int = 9, thresholds=(0.001, 0.005, 0.02),
            criterion: str = "eta", tier_methods=DEFAULT_TIERS) -> dict:
    """Run the benchmark on ``meshes`` (list of (name, Mesh)); returns the result record.

    The record has one entry per mesh and one, ``"all"``, for the fragments of every mesh
    together (in that order); see the module docstring for the fields. ``tier_methods``:
    the classes of ``tiered`` (cheapest first, ending with ``exact``; empty: no ``tiered``).
    """
    from ..criteria import face_criteria
    from ..guard import decide_normalize
    from ..kernels.tiers import check_methods
    from ..render.camera import DEFAULT_VIEW_DIR
    from ..render.tiers import FaceTiers
    from ..scene import DEFAULT_SCENE

    tier_methods = check_methods(tier_methods) if tier_methods else ()

    light = -np.asarray(DEFAULT_SCENE.lights[0].direction, dtype=np.float64)
    light = light / np.linalg.norm(light)
    half = light + DEFAULT_VIEW_DIR
    half = half / np.linalg.norm(half)
    sets = []
    pooled = {t: [] for t in thresholds}
    pooled_tiers = {t: [] for t in thresholds}
    parts = []
    offset = 0
    for name, mesh in meshes:
        f, cnf, b = _fragments_of(mesh, size)
        crit = face_criteria(mesh.corner_normals, criteria=[criterion, "bound", "excess"])
        flags = {t: np.asarray(decide_normalize(crit, criterion=criterion, threshold=t,
                                                face_degenerate=mesh.face_degenerate).normalize,
                               bool) for t in thresholds}
        tiers = {t: _face_tiers(crit, mesh, t, tier_methods) for t in thresholds} \
            if tier_methods else {}
        sets.append(_measure_set(name, f, cnf, b, flags, mesh.n_faces, light, half, repeats,
                                 tiers))
        for t in thresholds:
            pooled[t].append(flags[t])
            if tiers:
                pooled_tiers[t].append(tiers[t])
        parts.append((f + offset, cnf, b))
        offset += mesh.n_faces
    if len(parts) > 1:
        f = np.concatenate([p[0] for p in parts])
        cnf = np.ascontiguousarray(np.concatenate([p[1] for p in parts]))
        b = np.ascontiguousarray(np.concatenate([p[2] for p in parts]))
        flags = {t: np.concatenate(pooled[t]) for t in thresholds}
        tiers = {t: (FaceTiers(tier=np.concatenate([x[0].tier for x in v]), methods=tier_methods),
                     np.concatenate([x[1] for x in v])) for t, v in pooled_tiers.items() if v}
        sets.append(_measure_set("all", f, cnf, b, flags, offset, light, half, repeats, tiers))
    import numba
    return {
        "benchmark": "shading", "size": list(size), "repeats": int(repeats),
        "criterion": criterion, "thresholds": list(thresholds), "shininess": list(SHININESS),
        "tier_methods": list(tier_methods),
        "timing": {"block_fragments": BLOCK, "inner_repeats": INNER, "chunk_fragments": CHUNK,
                   "threads": 1},
        "light": light.tolist(), "half_vector": half.tolist(), "visible_level": VISIBLE,
        "machine": {"python": sys.version.split()[0], "numpy": np.__version__,
                    "numba": numba.__version__, "platform": platform.platform(),
                    "processor": platform.processor() or platform.machine(),
                    "threads_used": 1},
        "sets": sets,
    }


def _fmt(x, nd=3):
    if x == 0:
        return "0"
    return f"{x:.{nd}g}"


def format_table(result, set_name: str | None = None) -> str:
    """Markdown table of one set (default: ``all``, else the last)."""
    sets = result["sets"]
    s = next((x for x in sets if x["name"] == (set_name or "all")), sets[-1])
    head = ("| method | ns/frag best | overhead best (ns) | ns/frag median (min) | IQR"
            " | overhead vs none, paired median (ns) | streamed ns/frag"
            " | diffuse max | diffuse mean | spec n=8 max | n=32 max | n=128 max | skip (frag) |")
    lines = [f"Set `{s['name']}`: {s['n_fragments']} fragments, {s['n_faces']} faces "
             f"({s['fragments_per_face']:.2f} fragments per face); "
             f"max length shortfall 1 - |N| = {_fmt(s['length_shortfall']['max'])}.", "",
             head, "|" + "---|" * 13]
    for label, e in s["methods"].items():
        t = e["ns_per_fragment"]
        skip = f"{100 * e['skip_rate_fragments']:.1f} %" if "skip_rate_fragments" in e else ""
        if "tier_shares_fragments" in e:
            skip = _shares_text(e["tier_shares_fragments"])
        lines.append(
            f"| {label} | {e['ns_per_fragment_best']:.2f} | {e['overhead_best_ns']:+.2f} | "
            f"{t['median']:.2f} ({t['min']:.2f}) | {t['iqr']:.2f} | {e['overhead_ns']:+.2f} | "
            f"{e['ns_per_fragment_streaming']['median']:.2f} | {_fmt(e['diffuse']['max'])} | {_fmt(e['diffuse']['mean'])} | "
            f"{_fmt(e['specular']['8']['max'])} | {_fmt(e['specular']['32']['max'])} | "
            f"{_fmt(e['specular']['128']['max'])} | {skip} |")
    return "\n".join(lines)


def _shares_text(shares) -> str:
    return " / ".join(f"{m} {100 * v:.1f}" for m, v in shares.items()) + " %"


def tier_table(result) -> str:
    """Markdown: per set and threshold, binary adaptive against tiered (issue 16).

    Columns: best ns per fragment of each (the timed loops branch per fragment), the batched
    model of each (one batch per class: class shares x each method's best ns), the largest
    measured diffuse error of each and the largest proven error of a face shaded by tiered,
    adaptive's skip rate and tiered's class shares of the fragments.
    """
    lines = ["| set | threshold | adaptive ns | tiered ns | adaptive batched model ns | "
             "tiered batched model ns | adaptive diffuse max | tiered diffuse max | "
             "tiered proven max | adaptive skip (frag) | tiered classes (frag) |",
             "|" + "---|" * 11]
    for s in result["sets"]:
        for t in result["thresholds"]:
            a = s["methods"].get(f"adaptive@{t:g}")
            e = s["methods"].get(f"tiered@{t:g}")
            if a is None or e is None:
                continue
            lines.append(
                f"| {s['name']} | {t:g} | {a['ns_per_fragment_best']:.2f} | "
                f"{e['ns_per_fragment_best']:.2f} | {a['batched_model_ns']:.2f} | "
                f"{e['batched_model_ns']:.2f} | "
                f"{_fmt(a['diffuse']['max'])} | {_fmt(e['diffuse']['max'])} | "
                f"{_fmt(e['proven_error_max'])} | {100 * a['skip_rate_fragments']:.1f} % | "
                f"{_shares_text(e['tier_shares_fragments'])} |")
    return "\n".join(lines)


def density_table(result) -> str:
    """Markdown: per mesh, best ns/fragment of each method and the adaptive skip rates."""
    sets = result["sets"]
    labels = list(sets[0]["methods"])
    lines = ["| set | faces | frag/face | " + " | ".join(labels) + " |",
             "|" + "---|" * (3 + len(labels))]
    for s in sets:
        cells = []
        for label in labels:
            e = s["methods"][label]
            c = f"{e['ns_per_fragment_best']:.2f}"
            if "tier_shares_fragments" in e:
                c += f" ({100 * e['skip_rate_fragments']:.0f} % none)"
            elif "skip_rate_fragments" in e:
                c += f" ({100 * e['skip_rate_fragments']:.0f} % skip)"
            cells.append(c)
        lines.append(f"| {s['name']} | {s['n_faces']} | {s['fragments_per_face']:.2f} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(result, path, set_name: str | None = None, floor: float = 1e-9) -> Path:
    """Write :func:`figure` as a PNG to ``path``."""
    import matplotlib.pyplot as plt
    fig = figure(result, set_name, floor)
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def frame_timing(level: int = 8, size=(1024, 1024), repeats: int = 5) -> dict:
    """Seconds of one frame (project + rasterize + shade ``exact``) of an icosphere.

    Level 8 has 1,310,720 faces. The first call (compile or cache load) is not counted;
    median and min over ``repeats`` frames, with all threads numba uses. ``frame_cpu_s`` is
    the CPU time of the process over the frame, all threads summed (it does not grow when
    other jobs share the machine, unlike the wall time).
    """
    from numba import get_num_threads

    from ..render.core import rasterize_mesh, shading_params
    from ..render.shade import shade
    from ..scene import DEFAULT_SCENE

    m = sphere_mesh(level)
    cn = np.ascontiguousarray(m.corner_normals, dtype=np.float32)
    verts = np.ascontiguousarray(m.vertices, dtype=np.float32)
    flags = np.ones(m.n_faces, bool)
    raster, shading, total, cpu = [], [], [], []
    for r in range(repeats + 1):
        c0 = time.process_time()
        t0 = time.perf_counter()
        fid, bary, _, proj, _ = rasterize_mesh(m, size=size, dtype=np.float32)
        t1 = time.perf_counter()
        params = shading_params(m, DEFAULT_SCENE, proj, np.float32)
        t2 = time.perf_counter()
        shade((fid, bary), cn, verts, m.faces, "exact", flags, params)
        t3 = time.perf_counter()
        c3 = time.process_time()
        if r:
            cpu.append(c3 - c0)
            raster.append(t1 - t0)
            shading.append(t3 - t2)
            total.append((t1 - t0) + (t3 - t2))
    return {"faces": m.n_faces, "size": list(size), "threads": int(get_num_threads()),
            "covered_pixels": int((fid >= 0).sum()),
            "raster_s": _stats(raster), "shade_exact_s": _stats(shading),
            "frame_s": _stats(total), "frame_cpu_s": _stats(cpu)}


def _gl_sets(meshes, size, repeats, thresholds, criterion, tier_methods=()):
    """The GL measurement of every mesh (adaptive with the flags at the middle threshold,
    tiered with the classes at that threshold)."""
    from ..criteria import face_criteria
    from ..guard import decide_normalize
    from .shading_gl import gl_available, gl_measure

    renderer = gl_available()
    if renderer is None:
        return {"renderer": None, "note": "moderngl with an EGL context is not available"}
    t = sorted(thresholds)[len(thresholds) // 2] if thresholds else 0.005
    sets = []
    for name, mesh in meshes:
        crit = face_criteria(mesh.corner_normals, criteria=[criterion, "bound", "excess"])
        flags = decide_normalize(crit, criterion=criterion, threshold=t,
                                 face_degenerate=mesh.face_degenerate).normalize
        tiers = _face_tiers(crit, mesh, t, tier_methods)[0] if tier_methods else None
        r = gl_measure(mesh, flags=flags, size=size, rounds=max(3, repeats), tiers=tiers)
        for e in r["methods"].values():
            e.pop("image")
        r["name"] = name
        r["adaptive_threshold"] = t
        r["adaptive_skip_rate_faces"] = float(np.mean(~np.asarray(flags, bool)))
        sets.append(r)
    return {"renderer": renderer, "sets": sets,
            "note": "software rasterizer (Mesa llvmpipe) on the CPU" if "llvmpipe" in renderer
            else "GPU"}


def gl_table(gl) -> str:
    """Markdown: per mesh, ns per covered pixel and error of each shader (GL measurement)."""
    if not gl.get("sets"):
        return f"GL: not measured ({gl.get('note')})"
    labels = list(gl["sets"][0]["methods"])
    lines = [f"GL renderer: {gl['renderer']} ({gl['note']}); ns per covered pixel, min of rounds"
             " (overhead vs none) / max diffuse error", "",
             "| set | pixels | " + " | ".join(labels) + " |", "|" + "---|" * (2 + len(labels))]
    for s in gl["sets"]:
        cells = [f"{s['methods'][m]['ns_per_pixel']['min']:.2f} ({s['methods'][m]['overhead_ns']:+.2f})"
                 f" / {_fmt(s['methods'][m]['diffuse']['max'])}" for m in labels]
        lines.append(f"| {s['name']} | {s['covered_pixels']} | " + " | ".join(cells) + " |")
    draw_labels = list(gl["sets"][0].get("draws") or [])
    if draw_labels:
        lines += ["", "The reference renderer's programs (meshtool.render.gl; split = two draws, "
                  "two programs; per-face = one draw, a flag bit per gl_PrimitiveID; tiered = "
                  "one draw and program per class; tiered-per-face = one draw, a class byte "
                  "per gl_PrimitiveID):", "",
                  "| set | " + " | ".join(draw_labels) + " |", "|" + "---|" * (1 + len(draw_labels))]
        for s in gl["sets"]:
            d = s["draws"]
            cells = [f"{d[v]['ns_per_pixel']['min']:.2f} ({d[v]['overhead_ns']:+.2f}) / "
                     f"{_fmt(d[v]['diffuse']['max'])}" for v in draw_labels]
            lines.append(f"| {s['name']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _load_shared(rel):
    from ..render.flags import load_mesh
    p = SHARED_DIR / rel
    if not p.is_file():
        return None
    return load_mesh(p)


def main(argv=None) -> int:
    """Command line: ``python scripts/bench_shading.py [--quick] [--out DIR] ...``."""
    ap = argparse.ArgumentParser(prog="meshtool bench shading", description=__doc__.split("\n")[0])
    ap.add_argument("--mesh", action="append", default=[], help="mesh file (repeatable)")
    ap.add_argument("--spheres", default=None,
                    help="icosphere subdivision levels, comma separated ('' for none; "
                         "default 3,5,7, with --quick 2,3)")
    ap.add_argument("--no-shared", action="store_true",
                    help="skip the default meshes of the shared set")
    ap.add_argument("--size", default="512x512", help="coverage image WxH")
    ap.add_argument("--repeats", type=int, default=9, help="interleaved timing rounds")
    ap.add_argument("--thresholds", default="0.001,0.005,0.02", help="adaptive thresholds")
    ap.add_argument("--criterion", default="eta", choices=["eta", "eta-quadratic", "bound"])
    ap.add_argument("--tiers", default=",".join(DEFAULT_TIERS),
                    help="classes of the tiered method, cheapest first, ending with exact "
                         "('' for no tiered rows)")
    ap.add_argument("--out", default="bench_out", help="output folder")
    ap.add_argument("--quick", action="store_true",
                    help="tiny run (64x64, 3 rounds, no shared meshes)")
    ap.add_argument("--gl", action="store_true",
                    help="also time the same methods as GLSL shaders (moderngl + EGL; on a GPU "
                         "where there is one, else Mesa llvmpipe on the CPU): shading_gl.json")
    ap.add_argument("--frame", action="store_true",
                    help="also time a 1024x1024 frame of a 1.3M-face icosphere (raster + shade)")
    a = ap.parse_args(argv)
    try:
        w, h = (int(x) for x in a.size.lower().split("x"))
        thresholds = tuple(float(x) for x in a.thresholds.split(",") if x)
        spheres = a.spheres if a.spheres is not None else ("2,3" if a.quick else "3,5,7")
        levels = [int(x) for x in spheres.split(",") if x.strip()]
        tier_methods = tuple(x.strip() for x in a.tiers.split(",") if x.strip())
    except ValueError as exc:
        ap.error(str(exc))
    from ..errors import BadParameterError
    from ..kernels.tiers import check_methods
    try:
        tier_methods = check_methods(tier_methods) if tier_methods else ()
    except BadParameterError as exc:
        ap.error(f"--tiers: {exc}")
    if a.repeats < 1 or w < 1 or h < 1:
        ap.error("--repeats and --size must be positive")
    if a.quick:
        w, h, a.repeats, a.no_shared = 64, 64, 3, True
    from ..errors import MeshtoolError

    meshes = [(f"icosphere-{lv}", sphere_mesh(lv)) for lv in levels]
    try:
        for p in a.mesh:
            from ..render.flags import load_mesh
            meshes.append((Path(p).name, load_mesh(p)))
        if not a.no_shared:
            for rel in DEFAULT_SHARED:
                m = _load_shared(rel)
                if m is not None:
                    meshes.append((Path(rel).name, m))
    except MeshtoolError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if not meshes and not a.frame:
        ap.error("no meshes to measure")
    if not meshes:                      # --frame --spheres '' --no-shared: the frame only
        fr = frame_timing()
        print(json.dumps(fr, indent=1))
        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "frame.json").write_text(json.dumps(fr, indent=1) + "\n")
        return 0
    res = measure(meshes, size=(w, h), repeats=a.repeats, thresholds=thresholds,
                  criterion=a.criterion, tier_methods=tier_methods)
    if a.frame:
        res["frame"] = frame_timing()
    gl = _gl_sets(meshes, (w, h), a.repeats, thresholds, a.criterion, tier_methods) \
        if a.gl else None
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "shading.json").write_text(json.dumps(res, indent=1) + "\n")
    table = format_table(res)
    dens = density_table(res)
    tiers = tier_table(res) if tier_methods else ""
    (out / "shading.md").write_text(
        table + "\n\nns per fragment by mesh density:\n\n" + dens + "\n"
        + (f"\nbinary adaptive against tiered:\n\n{tiers}\n" if tiers else ""))
    plot(res, out / "shading.png")
    print(table)
    print()
    print(dens)
    if tiers:
        print()
        print(tiers)
    if a.frame:
        fr = res["frame"]
        print(f"\nframe: {fr['faces']} faces at {fr['size'][0]}x{fr['size'][1]}, "
              f"{fr['threads']} threads: raster {fr['raster_s']['median']:.3f} s + shade "
              f"{fr['shade_exact_s']['median']:.3f} s = {fr['frame_s']['median']:.3f} s "
              f"(median; min {fr['frame_s']['min']:.3f} s; CPU {fr['frame_cpu_s']['median']:.3f} s)")
    if gl is not None:
        (out / "shading_gl.json").write_text(json.dumps(gl, indent=1) + "\n")
        print()
        print(gl_table(gl))
    print(f"\nwrote {out / 'shading.json'}, {out / 'shading.md'}, {out / 'shading.png'}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
