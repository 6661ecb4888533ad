"""``meshtool info PATH...``: load meshes, compute normals and criteria, print a per-face summary.

For every file: faces, vertices, where the normals came from, degenerate and undefined faces,
quantiles of each criterion and the share of faces (and of surface area) that may skip
normalization at the threshold, and the loader's warnings. A file that cannot be read prints
one line ``error: PATH: reason`` on stderr; the other files are still summarized.

Exit codes: 0 every file summarized, 1 some files failed, 2 usage error.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import click

#: Quantiles printed for each criterion (over the faces whose value is finite).
QUANTILES = (("min", 0.0), ("p10", 0.1), ("p50", 0.5), ("p90", 0.9), ("p99", 0.99), ("max", 1.0))

#: Criteria summarized, CLI names (see meshtool.criteria.CRITERIA).
SUMMARY_CRITERIA = ("eta", "eta-quadratic", "eta-linear", "bound")


def _num(x):
    x = float(x)
    return x if math.isfinite(x) else None


def mesh_summary(mesh, *, threshold: float = 0.005) -> dict:
    """Per-file statistics of a loaded :class:`~meshtool.mesh.Mesh` (what ``info`` prints).

    Returns
    -------
    dict
        ``path, format, faces, vertices, normals_source, degenerate_faces, undefined_faces,
        threshold, criteria`` (per criterion: ``quantiles`` over finite values, ``infinite``
        count, ``skip_faces``, ``skip_rate`` by count and ``skip_rate_area`` by area, with
        the bake's rule: value <= threshold, finite, face not degenerate), ``warnings``.
    """
    import numpy as np

    from ..criteria import face_criteria
    from ..guard import skip_allowed
    from ..kernels.criteria import undefined_faces

    crit = face_criteria(mesh.corner_normals)
    area = mesh.face_areas()
    total_area = float(area.sum())
    degenerate = np.asarray(mesh.face_degenerate, dtype=bool)
    out = {
        "path": mesh.path, "format": mesh.format, "faces": mesh.n_faces,
        "vertices": mesh.n_vertices, "normals_source": mesh.normals_source,
        "degenerate_faces": int(degenerate.sum()),
        "undefined_faces": int(undefined_faces(mesh.corner_normals).sum()),
        "threshold": float(threshold), "criteria": {}, "warnings": list(mesh.warnings),
    }
    for name in SUMMARY_CRITERIA:
        v = crit.get(name)
        fin = v[np.isfinite(v)]
        q = ({k: _num(np.quantile(fin, p)) for k, p in QUANTILES} if len(fin)
             else {k: None for k, _ in QUANTILES})
        ok = skip_allowed(v, threshold) & ~degenerate
        n = mesh.n_faces
        out["criteria"][name] = {
            "quantiles": q, "infinite": int(np.isinf(v).sum()),
            "skip_faces": int(ok.sum()),
            "skip_rate": _num(ok.sum() / n) if n else None,
            "skip_rate_area": _num(area[ok].sum() / total_area) if total_area > 0 else None,
        }
    return out


def _fmt(x) -> str:
    if x is None:
        return "-"
    if x == 0:
        return "0"
    return f"{x:.3g}" if abs(x) >= 1e-3 else f"{x:.2e}"


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


def format_summary(s: dict) -> str:
    """The plain-text block ``info`` prints for one summary from :func:`mesh_summary`."""
    lines = [f"{s['path']}",
             f"  format {s['format']}, {s['faces']:,} faces, {s['vertices']:,} vertices, "
             f"normals {s['normals_source']}, {s['degenerate_faces']:,} degenerate faces, "
             f"{s['undefined_faces']:,} undefined (normalize = 1)"]
    head = ["criterion"] + [k for k, _ in QUANTILES] + ["inf", f"skip@{s['threshold']:g}",
                                                        "skip area"]
    rows = [head]
    for name, c in s["criteria"].items():
        rows.append([name] + [_fmt(c["quantiles"][k]) for k, _ in QUANTILES]
                    + [str(c["infinite"]), _pct(c["skip_rate"]), _pct(c["skip_rate_area"])])
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    for r in rows:
        lines.append("  " + "  ".join(x.ljust(w) if i == 0 else x.rjust(w)
                                      for i, (x, w) in enumerate(zip(r, widths))))
    for w in s["warnings"]:
        lines.append(f"  warning: {w}")
    return "\n".join(lines)


def _expand(paths):
    from ..io import MESH_EXTENSIONS
    for p in paths:
        q = Path(p)
        if q.is_dir():
            found = sorted(x for x in q.rglob("*")
                           if x.is_file() and x.suffix.lower() in MESH_EXTENSIONS)
            yield from (str(x) for x in found)
        else:
            yield p


@click.command(name="info")
@click.argument("paths", nargs=-1, required=True, type=click.Path())
@click.option("--threshold", type=float, default=0.005, show_default=True,
              help="A face may skip normalization where its criterion is at most this.")
@click.option("--normals", type=click.Choice(["auto", "file", "area", "angle", "uniform"]),
              default="auto", show_default=True,
              help="auto: authored normals where present, else angle-weighted.")
@click.option("--crease-angle", "crease_angle_deg",
              type=click.FloatRange(0, 180, min_open=True), default=None, metavar="DEG",
              help="Split computed normals at edges sharper than DEG degrees.")
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON list of per-file summaries instead of text.")
def command(paths, threshold, normals, crease_angle_deg, as_json):
    """Load meshes, compute normals and criteria, print a per-face summary.

    PATH: mesh files (PLY, OBJ, STL, OFF, glTF, GLB) or folders (searched recursively).
    """
    from ..errors import MeshtoolError
    from ..loading import load

    if not math.isfinite(threshold):
        raise click.UsageError(f"--threshold must be a finite number, got {threshold}")
    summaries = []
    failed = 0
    first = True
    for path in _expand(paths):
        try:
            mesh = load(path, normals=normals, crease_angle_deg=crease_angle_deg)
            s = mesh_summary(mesh, threshold=threshold)
        except MeshtoolError as exc:
            failed += 1
            msg = str(exc) if exc.path else f"{path}: {exc}"
            click.echo(f"error: {msg}", err=True)
            continue
        except Exception as exc:   # a bug, not bad data: still one line, other files go on
            failed += 1
            click.echo(f"error: {path}: internal error ({type(exc).__name__}: {exc})", err=True)
            continue
        s["path"] = str(path)
        if as_json:
            summaries.append(s)
        else:
            if not first:
                click.echo("")
            click.echo(format_summary(s))
            first = False
    if as_json:
        click.echo(json.dumps(summaries, indent=2))
    click.get_current_context().exit(1 if failed else 0)
