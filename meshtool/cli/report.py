"""``meshtool report``: HTML + JSON report of skip rate against mesh density."""

from __future__ import annotations

import click

from ._options import batch_options, open_executor, output_option
from .lod import chain_kwargs, chain_options, file_progress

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
@batch_options
def command(inputs, output, ratios, refine, thresholds, reference_threshold, criteria, normals,
            crease_angle_deg, max_refined_faces, tiers, no_pictures, no_render, bench, jobs,
            executor, scheduler, quiet, verbose):
    """HTML + JSON report of skip rate against mesh density.

    INPUT... are mesh files or folders (searched recursively). Writes OUTPUT/index.html (one
    page, its pictures in OUTPUT/img/, linked relatively: the folder can be copied) and
    OUTPUT/report.json (every number of the page). Exit code 1 when some inputs failed (the
    page lists them with their reason) or no mesh file was found.
    """
    from ..batch import NoInputError
    from ..errors import BadParameterError, MeshtoolError
    from ..report import write_report

    progress = file_progress(verbose, quiet)
    try:
        with open_executor(executor, scheduler, jobs, quiet) as pool:
            res = write_report(
                inputs, output, **chain_kwargs(ratios, refine, thresholds, criteria, normals,
                                               crease_angle_deg, max_refined_faces, tiers),
                reference_threshold=reference_threshold, pictures=not no_pictures,
                render=not no_render, bench=bench, progress=progress, jobs=jobs, executor=pool)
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
