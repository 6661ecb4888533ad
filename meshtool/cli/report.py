"""``meshtool report``: HTML + JSON report of skip rate against mesh density."""

from __future__ import annotations

import click

from ._options import batch_options, open_executor, output_option
from .lod import chain_kwargs, chain_options, file_progress

#: The default subset of --downstream (meshtool.downstream.REPORT_ROWS / REPORT_STEPS; not
#: imported here: `meshtool --help` stays light).
REPORT_ROWS = ("split", "features")
REPORT_STEPS = ("gltfpack", "gltfpack -ke", "gltfpack -vn 16", "gt weld")

__all__ = ["command"]


@click.command(name="report")
@click.argument("inputs", nargs=-1, required=True, type=click.Path())
@output_option("Output folder: index.html, report.json and img/ are written there.", folder=True,
               aliases=("--out",))
@chain_options
@click.option("--reference-threshold", type=float, default=None,
              help="Threshold of the plots and main tables (default: the middle one).")
@click.option("--no-pictures", is_flag=True, help="Leave out the faces-by-flag pictures.")
@click.option("--no-render", is_flag=True, help="Leave out the shading simulator's images.")
@click.option("--bench", "bench", type=click.Path(dir_okay=False), default=None,
              help="shading.json of `meshtool bench shading`: add its plot and table.")
@click.option("--downstream", is_flag=True,
              help="Add the survival matrix of the input files: each baked in each encoding, "
                   "through each downstream tool (survived % / unsafe).")
@click.option("--downstream-steps", default=",".join(REPORT_STEPS), show_default=True,
              metavar="S,..", help="Downstream steps (columns) of --downstream.")
@click.option("--downstream-rows", default=",".join(REPORT_ROWS), show_default=True,
              metavar="R,..", help="Encodings (rows) of --downstream: ply, split, portable, "
                                   "features, usd.")
@batch_options
def command(inputs, output, ratios, refine, thresholds, reference_threshold, criteria, normals,
            crease_angle_deg, max_refined_faces, tiers, no_pictures, no_render, bench,
            downstream, downstream_steps, downstream_rows, jobs, executor, scheduler, quiet,
            verbose):
    """HTML + JSON report of skip rate against mesh density.

    INPUT... are mesh files or folders (searched recursively). Writes OUTPUT/index.html (one
    page, its pictures in OUTPUT/img/, linked relatively: the folder can be copied) and
    OUTPUT/report.json (every number of the page). Exit code 1 when some inputs failed (the
    page lists them with their reason) or no mesh file was found. With --downstream the page
    and the JSON also hold the survival matrix of the input files (docs/integration.md).
    """
    from ..batch import NoInputError
    from ..errors import BadParameterError, MeshtoolError
    from ..report import write_report

    progress = file_progress(verbose, quiet)
    try:
        with open_executor(executor, scheduler, jobs, quiet) as pool:
            matrix = (_survival(inputs, downstream_rows, downstream_steps, jobs, pool, quiet)
                      if downstream else None)
            res = write_report(
                inputs, output, **chain_kwargs(ratios, refine, thresholds, criteria, normals,
                                               crease_angle_deg, max_refined_faces, tiers),
                reference_threshold=reference_threshold, pictures=not no_pictures,
                render=not no_render, bench=bench, downstream=matrix, progress=progress,
                jobs=jobs, executor=pool)
    except NoInputError as exc:
        raise click.ClickException(str(exc)) from None
    except BadParameterError as exc:
        raise click.BadParameter(str(exc)) from None
    except MeshtoolError as exc:
        raise click.ClickException(str(exc)) from None
    if not quiet:
        n = len(res.document["meshes"])
        click.echo(f"wrote {res.html_path} and {res.json_path} ({n} meshes, "
                   f"{len(res.failures)} failed, {res.seconds['total_before_write']:.1f} s)")
    return 1 if res.failures else 0


def _survival(inputs, rows, steps, jobs, executor, quiet) -> dict:
    """The survival matrix of the report's mesh files, made in a working folder that is
    removed after (the cells keep the numbers, not the tools' outputs)."""
    import tempfile

    from ..downstream import check_rows, check_steps, run_matrix
    from ..lod import expand_inputs
    rows, steps = check_rows(rows), check_steps(steps)     # before any file is read
    files, _ = expand_inputs(inputs)
    log = None if quiet else (lambda line: click.echo(f"downstream: {line}", err=True))
    with tempfile.TemporaryDirectory(prefix="meshtool-downstream-") as work:
        return run_matrix(files, work, rows=rows, steps=steps, jobs=jobs, executor=executor,
                          log=log)
