"""``meshtool report``: HTML + JSON report of skip rate against mesh density."""

from __future__ import annotations

import click

from ._executor import executor_options, open_executor
from .lod import chain_kwargs, chain_options

__all__ = ["command"]


@click.command(name="report")
@click.argument("inputs", nargs=-1, required=True, type=click.Path())
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False), required=True,
              help="Output folder: index.html and report.json are written there.")
@chain_options
@click.option("--reference-threshold", type=float, default=None,
              help="Threshold of the plots and main tables (default: the middle one).")
@click.option("--no-pictures", is_flag=True, help="Leave out the faces-by-flag pictures.")
@click.option("--no-render", is_flag=True, help="Leave out the shading simulator's images.")
@click.option("--bench", "bench", type=click.Path(dir_okay=False), default=None,
              help="shading.json of `meshtool bench shading`: add its plot and table.")
@executor_options
def command(inputs, out_dir, ratios, refine, thresholds, reference_threshold, criteria, normals,
            crease_angle_deg, max_refined_faces, no_pictures, no_render, bench, executor,
            scheduler):
    """HTML + JSON report of skip rate against mesh density.

    INPUT... are mesh files or folders (searched recursively). Writes OUT/index.html (one
    page, its pictures in OUT/img/, linked relatively: the folder can be copied) and
    OUT/report.json (every number of the page). Exit code 1 when some inputs failed (the
    page lists them with their reason).
    """
    from ..errors import BadParameterError, MeshtoolError
    from ..report import write_report

    def progress(i, n, rec):
        what = (f"FAILED {rec.error}" if rec.error else
                f"{rec.path}: {len(rec.levels)} levels, {sum(rec.seconds.values()):.1f} s")
        click.echo(f"[{i}/{n}] {what}", err=True)

    try:
        with open_executor(executor, scheduler, None, quiet=False) as pool:
            res = write_report(
                inputs, out_dir, **chain_kwargs(ratios, refine, thresholds, criteria, normals,
                                                crease_angle_deg, max_refined_faces),
                reference_threshold=reference_threshold, pictures=not no_pictures,
                render=not no_render, bench=bench, progress=progress, executor=pool)
    except BadParameterError as exc:
        raise click.BadParameter(str(exc)) from exc
    except MeshtoolError as exc:
        raise click.ClickException(str(exc)) from exc
    for _, reason in res.failures:
        click.echo(f"failed: {reason}", err=True)
    n = len(res.document["meshes"])
    click.echo(f"wrote {res.html_path} and {res.json_path} ({n} meshes, "
               f"{len(res.failures)} failed, {res.seconds['total_before_write']:.1f} s)")
    return 1 if res.failures else 0
