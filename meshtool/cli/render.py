"""``meshtool render MESH -o OUT.png``: software-render a mesh with one normalization method.

Exit codes: 0 written (and, with ``--compare``, no pixel breaks its face's bound),
1 the mesh could not be read or rendered, or some pixel breaks the bound, 2 usage error.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

METHOD_CHOICES = ["exact", "rsqrt", "taylor", "newton", "slerp", "none", "adaptive"]


def _parse_size(text: str):
    try:
        w, h = text.lower().split("x")
        w, h = int(w), int(h)
    except ValueError:
        raise click.BadParameter(f"expected WxH (e.g. 512x512), got {text!r}",
                                 param_hint="'--size'") from None
    if w < 1 or h < 1 or w > 16384 or h > 16384:
        raise click.BadParameter(f"width and height must be in 1..16384, got {text!r}",
                                 param_hint="'--size'")
    return w, h


def _json_safe(obj):
    import math
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


@click.command(name="render")
@click.argument("mesh", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Output PNG.")
@click.option("--method", type=click.Choice(METHOD_CHOICES), default="adaptive",
              show_default=True, help="Per-pixel normalization method.")
@click.option("--scene", "scene_path", type=click.Path(dir_okay=False), default=None,
              help="Scene file (.toml / .json): lights, cameras, materials.")
@click.option("--size", "size", default="512x512", show_default=True, help="Image size WxH.")
@click.option("--camera", "camera", type=int, default=0, show_default=True,
              help="Index of the scene camera (default camera fitted to the mesh if none).")
@click.option("--criterion", type=click.Choice(["eta", "eta-quadratic", "eta-linear", "bound"]),
              default="eta", show_default=True,
              help="Criterion of the computed flags (adaptive, when the file has none).")
@click.option("--threshold", type=float, default=None,
              help="Threshold of the computed flags (default: the scene's diffuse budget, "
                   "else 0.005).")
@click.option("--flags", "flags_mode", type=click.Choice(["auto", "file", "compute"]),
              default="auto", show_default=True,
              help="auto: the flags baked into the file (PLY normalize property, glTF split or "
                   "portable layout) if present, else computed.")
@click.option("--compare", is_flag=True,
              help="Write reference | method | error heat map (+ colour bar) to OUT.png and the "
                   "error metrics to OUT.json.")
@click.option("--float64", "use_f64", is_flag=True, help="Shade in float64 (default float32).")
def command(mesh, output, method, scene_path, size, camera, criterion, threshold, flags_mode,
            compare, use_f64):
    """Render MESH with a normalization method; with --compare, measure its error.

    Every run checks the claim of the flags: on every face, the relative diffuse error of
    skipping normalization must be at most the face's bound. Pixels that break it are
    reported (and make the exit code 1).
    """
    import numpy as np

    from ..errors import MeshtoolError

    wh = _parse_size(size)
    try:
        scene = None
        cam = None
        if scene_path is not None:
            from ..scene import load_scene
            scene = load_scene(scene_path)
            cam = camera if scene.cameras else None
        elif camera:
            raise click.UsageError("--camera needs --scene with cameras")
        from ..render import render_views
        from ..render.flags import load_for_render, load_mesh
        from ..render.images import write_compare, write_png

        if flags_mode == "compute":
            m, flags = load_mesh(mesh), None
        else:
            m, flags = load_for_render(mesh)
            if flags_mode == "file" and flags is None:
                raise MeshtoolError("no 'normalize' face property in the file (--flags file)", mesh)
        if threshold is None:
            threshold = float(scene.diffuse_budget) if scene is not None else 0.005
        methods = ("exact", method)
        rr = render_views(m, normalize=flags, scene=scene, size=wh, methods=methods, camera=cam,
                          criterion=criterion, threshold=threshold,
                          dtype=np.float64 if use_f64 else np.float32)
        out = Path(output)
        if compare:
            from ..render.metrics import relative_error
            err, _ = relative_error(rr.intensity[method], rr.intensity["exact"], rr.covered)
            write_compare(out, rr.images["exact"], rr.images[method], err, rr.covered,
                          method=method, title=f"{Path(mesh).name}: {method}")
            report = {
                "mesh": str(mesh), "method": method, "size": list(wh),
                "flags": "file" if flags is not None else f"computed ({criterion} <= {threshold:g}"
                         f"{', specular guard' if scene is not None else ''})",
                "terms": rr.terms, "metrics": rr.metrics[method],
                "reference": "exact", "bound_check": rr.bound_check.summary(),
                "timings_s": rr.timings,
            }
            jpath = out.with_suffix(".json")
            jpath.write_text(json.dumps(_json_safe(report), indent=2) + "\n")
            click.echo(f"wrote {out} and {jpath}")
            mt = rr.metrics[method]
            click.echo(f"{method}: max rel error {mt['max_rel_error']:.3g}, mean "
                       f"{mt['mean_rel_error']:.3g}, >= half level {100 * mt['frac_half_level']:.2f} %, "
                       f"PSNR {mt['psnr_db']:.1f} dB")
        else:
            write_png(out, rr.images[method])
            click.echo(f"wrote {out}")
    except MeshtoolError as exc:
        raise click.ClickException(str(exc)) from None
    except OSError as exc:
        raise click.ClickException(f"{output}: {exc.strerror or exc}") from None

    bc = rr.bound_check
    if bc is not None and not bc.ok:
        click.echo(f"bound check FAILED: {len(bc.violations)} of {bc.n_checked} lit pixels have a "
                   "diffuse error of skipping above their face's bound:", err=True)
        for w in bc.summary(limit=10)["worst"]:
            click.echo(f"  pixel (row {w['row']}, col {w['col']}) face {w['face']}: measured "
                       f"{w['measured']:.6g} > bound {w['bound']:.6g}", err=True)
        raise click.exceptions.Exit(1)
    if bc is not None:
        click.echo(f"bound check: {bc.n_checked} lit pixels, every one within its face's bound")
    return 0
