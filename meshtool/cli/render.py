"""``meshtool render MESH -o OUT.png``: render a mesh with one normalization method.

``--backend cpu`` (default): the software renderer, with the bound check.
``--backend gl``: the OpenGL reference renderer (:mod:`meshtool.render.gl`, moderngl + EGL)
drawing the baked file as a renderer would (split draws, or ``--gl-variant per-face``).

Exit codes: 0 written (and, with ``--compare``, no pixel breaks its face's bound),
1 the mesh could not be read or rendered (no EGL context for ``--backend gl``), or some
pixel breaks the bound, 2 usage error.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from ._options import normals_options, parse_tiers, threshold_option

METHOD_CHOICES = ["exact", "rsqrt", "taylor", "newton", "slerp", "none", "adaptive", "tiered"]
#: What the GL backend draws per method: every face normalizing, none, or the file's flags
#: (adaptive) or classes (tiered).
GL_METHODS = {"exact": True, "none": False, "adaptive": None, "tiered": None}
#: Default of ``--tiers``.
DEFAULT_TIERS = "none,newton,taylor,exact"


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
@threshold_option(help="Threshold of the computed flags, a number in [0, 1] (default: the "
                       "scene's diffuse budget, else 0.005).")
@normals_options
@click.option("--flags", "flags_mode", type=click.Choice(["auto", "file", "compute"]),
              default="auto", show_default=True,
              help="auto: the flags baked into the file (PLY normalize property, glTF split or "
                   "portable layout) if present, else computed.")
@click.option("--compare", is_flag=True,
              help="Write reference | method | error heat map (+ colour bar) to OUT.png and the "
                   "error metrics to OUT.json.")
@click.option("--float64", "use_f64", is_flag=True, help="Shade in float64 (default float32).")
@click.option("--backend", type=click.Choice(["cpu", "gl"]), default="cpu", show_default=True,
              help="cpu: the software renderer (bound check); gl: OpenGL through moderngl + EGL "
                   "(a GPU, else Mesa's llvmpipe), methods exact, none, adaptive.")
@click.option("--gl-variant", type=click.Choice(["split", "per-face"]), default="split",
              show_default=True,
              help="GL adaptive: two programs and draws per primitive (split), or one draw "
                   "reading the flag per triangle by gl_PrimitiveID (per-face); GL tiered: one "
                   "program per class, or one draw reading the class per triangle.")
@click.option("--tiers", "tiers_text", default=DEFAULT_TIERS, show_default=True,
              metavar="METHODS",
              help="--method tiered: the classes of computed classes, cheapest first, ending "
                   "with exact (a file's own classes are used when it has them).")
def command(mesh, output, method, scene_path, size, camera, criterion, threshold, normals,
            crease_angle_deg, flags_mode, compare, use_f64, backend, gl_variant, tiers_text):
    """Render MESH with a normalization method; with --compare, measure its error.

    --backend gl draws the baked file with OpenGL (moderngl + EGL; a GPU, else Mesa's
    llvmpipe) as a renderer would: the split glTF primitives or the PLY's normalize groups
    with two programs, or (--gl-variant per-face) one draw reading the flag per triangle.

    Every run checks the claim of the flags: on every face, the relative diffuse error of
    skipping normalization must be at most the face's bound. Pixels that break it are
    reported (and make the exit code 1). --method tiered shades each face with its class's
    method (the file's tier classes, else computed with --tiers at --threshold) and checks
    every pixel against its class's proven error the same way.
    """
    import numpy as np

    from ..errors import MeshtoolError
    from ..guard import flags_digest

    wh = _parse_size(size)
    tier_methods = parse_tiers(tiers_text)
    try:
        scene = None
        cam = None
        if scene_path is not None:
            from ..scene import load_scene
            scene = load_scene(scene_path)
            cam = camera if scene.cameras else None
        elif camera:
            raise click.UsageError("--camera needs --scene with cameras")
        if threshold is None:
            threshold = float(scene.diffuse_budget) if scene is not None else 0.005
        policy = dict(normals=normals, crease_angle_deg=crease_angle_deg)
        if backend == "gl":
            return _render_gl(mesh, output, method, scene, camera, wh, criterion, threshold,
                              flags_mode, compare, use_f64, gl_variant, policy, tier_methods)
        from ..render import render_views
        from ..render.images import write_compare, write_png

        m, flags = _load(mesh, flags_mode, policy) if flags_mode != "compute" else (None, None)
        digest = None
        if flags is None:       # the bake's flags, decided per canonical face (one truth)
            from ..render.flags import bake_for_render
            m, world_flags, canonical = bake_for_render(
                mesh, **policy, criterion=criterion, threshold=threshold, scene=scene)
            digest = flags_digest(canonical)
        tiers = _load_tiers(mesh, m, flags_mode) if method == "tiered" else None
        methods = ("exact", method)
        rr = render_views(m, normalize=flags if flags is not None else world_flags,
                          scene=scene, size=wh, methods=methods, camera=cam,
                          criterion=criterion, threshold=threshold,
                          dtype=np.float64 if use_f64 else np.float32, tiers=tiers,
                          tier_methods=tier_methods)
        for w in rr.warnings:
            click.echo(f"warning: {mesh}: {w}", err=True)
        # the bound check's record: OUT.json holds it, the printed line is made from it
        bc_summary = rr.bound_check.summary() if rr.bound_check is not None else None
        out = Path(output)
        if compare:
            from ..render.metrics import relative_error
            err, _ = relative_error(rr.intensity[method], rr.intensity["exact"], rr.covered)
            write_compare(out, rr.images["exact"], rr.images[method], err, rr.covered,
                          method=method, title=f"{Path(mesh).name}: {method}")
            report = {
                "mesh": str(mesh), "method": method, "size": list(wh),
                "flags": "file" if flags is not None else _computed_note(criterion, threshold,
                                                                         scene),
                "flags_sha256": digest or flags_digest(rr.normalize),
                "faces_normalize": int(np.count_nonzero(rr.normalize)),
                "terms": rr.terms, "metrics": rr.metrics[method],
                "reference": "exact", "bound_check": bc_summary, "warnings": list(rr.warnings),
                "timings_s": rr.timings,
            }
            if rr.tiers is not None:
                report["tiers"] = "file" if tiers is not None else _computed_tiers_note(
                    rr.tiers.methods, threshold, criterion)
                report["tier_check"] = rr.tier_check.summary()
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

    failed = False
    if bc_summary is not None:
        from ..render.metrics import bound_check_line
        line = bound_check_line(bc_summary)
        if bc_summary["n_violations"]:
            click.echo(line, err=True)
            for w in bc_summary["worst"]:
                click.echo(f"  pixel (row {w['row']}, col {w['col']}) face {w['face']}: measured "
                           f"{w['measured']:.6g} > bound {w['bound']:.6g}", err=True)
            failed = True
        else:
            click.echo(line)
    if rr.tier_check is not None:
        failed |= _report_check(rr.tier_check, "per-class bound check", "a diffuse error "
                                "above their class's proven error", "every one within its "
                                "class's proven error")
    if failed:
        raise click.exceptions.Exit(1)
    return 0


def _report_check(bc, name, broken, held) -> bool:
    """Print a bound check's outcome; True when some pixel breaks it."""
    if bc is None:
        return False
    if not bc.ok:
        click.echo(f"{name} FAILED: {len(bc.violations)} of {bc.n_checked} lit pixels have "
                   f"{broken}:", err=True)
        for w in bc.summary(limit=10)["worst"]:
            click.echo(f"  pixel (row {w['row']}, col {w['col']}) face {w['face']}: measured "
                       f"{w['measured']:.6g} > bound {w['bound']:.6g}", err=True)
        return True
    click.echo(f"{name}: {bc.n_checked} lit pixels, {held}")
    return False


def _load_tiers(path, mesh, flags_mode):
    """The file's tier classes (None with ``--flags compute`` or without classes; an error
    with ``--flags file`` without classes)."""
    from ..errors import MeshtoolError
    from ..render.tiers import read_baked_tiers

    tiers = None if flags_mode == "compute" else read_baked_tiers(path, mesh)
    if tiers is None and flags_mode == "file":
        raise MeshtoolError("no tier classes in the file (PLY 'tier' property or split glTF "
                            "extras.meshtool.tier; --flags file)", path)
    return tiers


def _computed_tiers_note(methods, threshold, criterion):
    return (f"computed ({', '.join(methods)} within {threshold:g}; none where {criterion} "
            "skips, as bake --tiers)")


def _load(mesh, flags_mode, policy):
    """(Mesh, flags or None) as ``--flags`` says; MeshtoolError for ``file`` without flags.

    Computed flags are those of the file as ``meshtool bake`` reads it (the same normals
    policy, ``policy``), so ``--flags compute`` shows the flags the bake writes."""
    from ..errors import MeshtoolError
    from ..render.flags import load_for_render, load_mesh

    if flags_mode == "compute":
        return load_mesh(mesh, **policy), None
    m, flags = load_for_render(mesh, **policy)
    if flags_mode == "file" and flags is None:
        raise MeshtoolError("no 'normalize' face property in the file (--flags file)", mesh)
    return m, flags


def _computed_note(criterion, threshold, scene):
    return f"computed ({criterion} <= {threshold:g}{', specular guard' if scene else ''})"


def _render_gl(mesh, output, method, scene, camera, wh, criterion, threshold, flags_mode,
               compare, use_f64, variant, policy, tier_methods):
    """``--backend gl``: draw the file's own draws (or the loaded mesh's) with OpenGL."""
    from ..guard import flags_digest
    from ..render.gl import asset_from_mesh, read_gl_asset, render_gl
    from ..render.images import gray_rgb, write_compare, write_png
    from ..render.metrics import image_metrics, relative_error, to_uint8

    if use_f64:
        raise click.UsageError("--float64: the GL backend shades in float32 (use --backend cpu)")
    if method not in GL_METHODS:
        raise click.UsageError(f"--backend gl draws the methods {', '.join(GL_METHODS)}, not "
                               f"{method!r} (use --backend cpu)")
    cam = None
    if scene is not None and scene.cameras:
        if not 0 <= camera < len(scene.cameras):
            raise click.UsageError(f"scene has {len(scene.cameras)} cameras, no camera {camera}")
        cam = scene.cameras[camera]
    asset = None if flags_mode == "compute" else read_gl_asset(mesh, scene=scene)
    source = "file"
    if method == "tiered" and asset is not None and asset.tier_methods is None:
        asset = None                           # flags but no classes: compute the classes
    if asset is None and method == "tiered":
        from ..render.tiers import face_tiers

        m, _ = _load(mesh, "compute" if flags_mode == "compute" else "auto", policy)
        tiers = _load_tiers(mesh, m, flags_mode)
        if tiers is None:
            source = _computed_tiers_note(tier_methods, threshold, criterion)
            tiers = face_tiers(m, scene=scene, threshold=threshold, methods=tier_methods,
                               criterion=criterion)
        asset = asset_from_mesh(m, None, scene=scene, tiers=tiers)
    digest = None
    if asset is None:
        m, flags = _load(mesh, flags_mode, policy) if flags_mode != "compute" else (None, None)
        if flags is None:       # the bake's flags, decided per canonical face (one truth)
            from ..render.flags import bake_for_render
            source = _computed_note(criterion, threshold, scene)
            m, flags, canonical = bake_for_render(mesh, **policy, criterion=criterion,
                                                  threshold=threshold, scene=scene)
            digest = flags_digest(canonical)
        asset = asset_from_mesh(m, flags, scene=scene)
    img = render_gl(asset, scene=scene, camera=cam, size=wh, variant=variant,
                    force=GL_METHODS[method])
    out = Path(output)
    info = f"GL {img.renderer}, {img.draw_calls} draw calls"
    if compare:
        ref = render_gl(asset, scene=scene, camera=img.camera, size=wh, force=True)
        covered = ref.covered
        err, _ = relative_error(img.intensity, ref.intensity, covered)
        write_compare(out, gray_rgb(to_uint8(ref.intensity)), gray_rgb(to_uint8(img.intensity)),
                      err, covered, method=method, title=f"{Path(mesh).name}: {method} (GL)")
        mt = image_metrics(img.intensity, ref.intensity, covered)
        report = {"mesh": str(mesh), "method": method, "size": list(wh), "backend": "gl",
                  "gl_renderer": img.renderer, "gl_variant": img.variant,
                  "draw_calls": img.draw_calls, "flags": source,
                  "flags_sha256": digest, "metrics": mt,
                  "reference": "exact (GL, every face normalizing)", "bound_check": None,
                  "note": "the bound check runs on --backend cpu"}
        jpath = out.with_suffix(".json")
        jpath.write_text(json.dumps(_json_safe(report), indent=2) + "\n")
        click.echo(f"wrote {out} and {jpath} ({info})")
        click.echo(f"{method}: max rel error {mt['max_rel_error']:.3g}, mean "
                   f"{mt['mean_rel_error']:.3g}, >= half level {100 * mt['frac_half_level']:.2f} %, "
                   f"PSNR {mt['psnr_db']:.1f} dB")
    else:
        write_png(out, gray_rgb(to_uint8(img.intensity)))
        click.echo(f"wrote {out} ({info})")
    return 0
