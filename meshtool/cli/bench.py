"""``meshtool bench NAME [ARGS...]``: run ``meshtool.bench.NAME.main(ARGS)``.

NAME is one of kernels, bake, report, shading, distributed; the remaining arguments go to the benchmark
unchanged (``meshtool bench shading --help`` shows its own options).
"""

from __future__ import annotations

import importlib

import click

BENCHMARKS = {
    "kernels": "criteria kernels: numpy reference vs compiled, per face",
    "bake": "the bake pipeline on the shared meshes",
    "report": "skip rate against mesh density (report figures)",
    "shading": "per-fragment cost and error of each normalization method",
    "distributed": "files/s of a batch on Dask against the local process pool",
}


@click.command(name="bench", context_settings={"ignore_unknown_options": True,
                                               "allow_extra_args": True,
                                               "help_option_names": ["-h", "--help"]},
               add_help_option=False)
@click.argument("name", required=False)
@click.argument("args", nargs=-1, type=click.UNPROCESSED)
@click.pass_context
def command(ctx, name, args):
    """Benchmarks: NAME is kernels, bake, report, shading or distributed; ARGS go to the benchmark."""
    if name in (None, "-h", "--help"):
        click.echo(ctx.get_help())
        click.echo("\nBenchmarks:")
        for k, v in BENCHMARKS.items():
            click.echo(f"  {k:<8} {v}")
        return 0
    if name not in BENCHMARKS:
        raise click.UsageError(f"unknown benchmark {name!r}; choose from {', '.join(BENCHMARKS)}")
    try:
        mod = importlib.import_module(f"meshtool.bench.{name}")
    except ImportError as exc:
        raise click.UsageError(f"benchmark {name!r} is not available: {exc}") from None
    rc = mod.main(list(args))
    if rc:
        raise click.exceptions.Exit(int(rc))
    return 0
