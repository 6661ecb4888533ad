"""``meshtool info PATH...``: load meshes, compute normals and criteria, print a per-face summary.

For every file: faces, vertices, where the normals came from, degenerate and undefined faces,
quantiles of each criterion and the share of faces (and of surface area) that may skip
normalization at the threshold, the bake's flags (count and digest), and the loader's warnings
(one line per file). A file that cannot be read prints one line ``error: PATH: reason`` on
stderr; the other files are still summarized. The numbers come from :mod:`meshtool.info`.

Exit codes: 0 every file summarized, 1 some files failed or no mesh file was found, 2 usage
error.
"""

from __future__ import annotations

import json

import click

from ..info import QUANTILES, SUMMARY_CRITERIA, mesh_summary  # noqa: F401 - re-exported
from ._options import batch_options, echo_error, echo_warnings, normals_options, \
    open_executor, threshold_option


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
    faces = f"{s['faces']:,} faces"
    if "faces_mesh_space" in s:
        faces = (f"{s['faces_world_instances']:,} faces as placed by its nodes (world "
                 f"instances; {s['faces_mesh_space']:,} in its meshes, each primitive once, "
                 "as bake counts them)")
    lines = [f"{s['path']}",
             f"  format {s['format']}, {faces}, {s['vertices']:,} vertices, "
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
    fl = s.get("flags")
    if fl:
        lines.append(f"  flags ({fl['criterion']} <= {s['threshold']:g}, as baked): "
                     f"{fl['faces_normalize']:,} of {s['faces']:,} faces normalize, "
                     f"sha256 {fl['sha256'][:16]}")
    return "\n".join(lines)


@click.command(name="info")
@click.argument("paths", nargs=-1, required=True, type=click.Path())
@threshold_option(default=0.005)
@click.option("--criterion", type=click.Choice(list(SUMMARY_CRITERIA)), default="eta",
              show_default=True, help="Criterion of the flags line (the bake's flags).")
@normals_options
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON list of per-file summaries instead of text.")
@batch_options
def command(paths, threshold, criterion, normals, crease_angle_deg, as_json, jobs, executor,
            scheduler, quiet, verbose):
    """Load meshes, compute normals and criteria, print a per-face summary.

    PATH: mesh files (PLY, OBJ, STL, OFF, glTF, GLB) or folders (searched recursively).
    The numbers are the bake's: the same normals, the stored (float32) criteria, the same
    flags (the flags line gives their count and digest).
    """
    from ..batch import NoInputError
    from ..errors import BadParameterError
    from ..info import info_files

    def progress(rec):
        if rec.error:
            echo_error(rec.error)
        else:
            echo_warnings(rec.path, rec.warnings, verbose=verbose, quiet=quiet)

    try:
        with open_executor(executor, scheduler, jobs, quiet) as pool:
            records = info_files(paths, threshold=threshold, criterion=criterion, normals=normals,
                                 crease_angle_deg=crease_angle_deg, jobs=jobs, executor=pool,
                                 progress=progress)
    except NoInputError as exc:
        raise click.ClickException(str(exc)) from None
    except BadParameterError as exc:
        raise click.UsageError(str(exc)) from None
    summaries = [r.summary for r in records if r.summary is not None]
    if as_json:
        click.echo(json.dumps(summaries, indent=2))
    else:
        click.echo("\n\n".join(format_summary(s) for s in summaries))
    failed = sum(r.error is not None for r in records)
    click.get_current_context().exit(1 if failed else 0)
