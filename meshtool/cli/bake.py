"""``meshtool bake INPUT... -o OUTDIR``: a thin shell over :func:`meshtool.batch.bake_files`.

Exit codes: 0 every file baked (or up to date), 1 some files failed (the rest are written) or
no mesh file was found, 2 usage error (bad option, unreadable scene).
"""

from __future__ import annotations

import sys

import click

from ..criteria import CRITERIA
from ._options import batch_options, echo_error, echo_warnings, normals_options, \
    open_executor, output_option, parse_tiers, threshold_option


@click.command(name="bake")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(exists=False))
@output_option("Output folder; outputs mirror the inputs' relative paths (cube.obj -> "
               "cube.obj.ply, cube.ply -> cube.ply).", folder=True, aliases=("--out",))
@click.option("--criterion", type=click.Choice(list(CRITERIA)), default="eta", show_default=True,
              help="Value compared with the threshold (eta = paper eq. 1; bound = exact worst error).")
@threshold_option(help="A face may skip normalization where its criterion is at most T, a "
                       "number in [0, 1] [default: the scene's diffuse budget with --scene, "
                       "else 0.005].")
@normals_options
@click.option("--format", "fmt",
              type=click.Choice(["same", "ply", "glb", "gltf", "usd", "usda", "usdc"]),
              default="same", show_default=True,
              help="same: glTF in, glTF out; everything else to binary PLY. usd|usda|usdc: "
                   "OpenUSD (needs usd-core: pip install 'meshtool[usd]').")
@click.option("--gltf-layout", type=click.Choice(["split", "portable", "features"]),
              default="split", show_default=True,
              help="split: two primitives per primitive; portable: unwelded with _ETA/_NORMALIZE; "
                   "features: the flag as an EXT_mesh_features feature ID (_FEATURE_ID_0), "
                   "_ETA/_BOUND as EXT_structural_metadata property attributes.")
@click.option("--scene", "scene", type=click.Path(dir_okay=False), default=None,
              help="Scene file (lights, cameras, materials) for the specular guard.")
@click.option("--asset-root", type=click.Path(file_okay=False), default=None, metavar="DIR",
              help="Inputs may read resources (glTF buffers and images, OBJ mtllib and maps, PLY "
                   "TextureFile) from anywhere inside DIR [default: each input's own folder].")
@click.option("--skip-outside-resources", is_flag=True,
              help="A resource outside the input's folder (or --asset-root) is listed under "
                   "'dropped' instead of failing the file.")
@click.option("--normal-bits", "normal_bits", type=click.Choice(["8", "10", "12", "16"]),
              default=None, metavar="N",
              help="Decide for the normals after N-bit snorm quantization as well (gltfpack "
                   "-vn N; 8 is gltfpack's default): 8, 10, 12 or 16 [default: none].")
@click.option("--tiers", "tiers_text", default=None, metavar="METHODS",
              help="Also write per-face normalization classes: an ordered subset of "
                   "none,newton,taylor,exact, cheapest first, ending with exact (e.g. "
                   "none,newton,exact). Each face gets the cheapest method whose proven error "
                   "is within the threshold; normalize = class other than none. PLY: face "
                   "property 'tier'; glTF split: one primitive per class "
                   "(extras.meshtool.tier); portable: _TIER; features: the meshtool_tier "
                   "feature IDs; USD: the meshtool:tier subsets and primvar [default: none, "
                   "the binary flag only].")
@batch_options
@click.option("--overwrite", is_flag=True, help="Rebake outputs that are already up to date.")
def command(inputs, output, criterion, threshold, normals, crease_angle_deg, fmt, gltf_layout,
            scene, asset_root, skip_outside_resources, normal_bits, tiers_text, jobs,
            executor, scheduler, quiet, verbose, overwrite):
    """Compute per-face normalize flags and write them into PLY / glTF files.

    INPUT: mesh files and folders (searched recursively). Writes OUTDIR/summary.json; reruns
    keep the outputs that are verified up to date.
    """
    from ..batch import FAILED, NoInputError, bake_files, plan_batch
    from ..errors import BadParameterError, MeshtoolError
    from ..kernels.prestart import prestart
    prestart()        # numba's start overlaps the planning and the first read (after this
    #                   thread's own imports: numpy's import lock is not waited for)

    tiers = parse_tiers(tiers_text)
    try:
        n_total = len(plan_batch(inputs, output, fmt=fmt))
    except NoInputError as exc:
        raise click.ClickException(str(exc)) from None
    except BadParameterError as exc:
        raise click.UsageError(str(exc)) from None
    show_bar = not quiet and sys.stderr.isatty()
    bar = _Progress(n_total) if show_bar else None

    def on_result(r):
        console = bar.console if bar else None
        if r.status == FAILED:
            echo_error(r.error, console)
            if verbose:
                for w in r.warnings:
                    if w.startswith("Traceback"):
                        click.echo(w.rstrip(), err=True)
        else:
            echo_warnings(r.input, r.warnings, verbose=verbose, quiet=quiet, console=console)
        if not quiet and r.status != FAILED and getattr(r, "dropped", ()):
            line = f"warning: {r.input}: dropped (the output cannot hold it): " + "; ".join(r.dropped)
            if console is not None:
                console.print(line, markup=False, highlight=False)
            else:
                click.echo(line, err=True)
        if bar:
            bar.advance(r)

    try:
        with open_executor(executor, scheduler, jobs, quiet) as pool:
            if bar:
                bar.start()
            results = bake_files(inputs, output, criterion=criterion, threshold=threshold,
                                 normals=normals, crease_angle_deg=crease_angle_deg, format=fmt,
                                 gltf_layout=gltf_layout, jobs=jobs, overwrite=overwrite,
                                 scene=scene, progress=on_result, executor=pool,
                                 asset_root=asset_root,
                                 skip_outside_resources=skip_outside_resources,
                                 normal_bits=None if normal_bits is None else int(normal_bits),
                                 tiers=tiers)
    except BadParameterError as exc:
        raise click.UsageError(str(exc)) from None
    except MeshtoolError as exc:
        raise click.ClickException(str(exc)) from None
    finally:
        if bar:
            bar.stop()
    if not quiet:
        _print_table(results, output)
    failed = sum(r.status == FAILED for r in results)
    click.get_current_context().exit(1 if failed else 0)


class _Progress:
    """rich progress bar on stderr: files done, faces/s, failures (terminals only)."""

    def __init__(self, total: int):
        import time

        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, \
            TimeElapsedColumn
        self.console = Console(stderr=True)
        self.progress = Progress(TextColumn("bake"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("{task.fields[rate]}"),
                                 TextColumn("{task.fields[failed]}"), TimeElapsedColumn(),
                                 console=self.console, transient=False)
        self.task = self.progress.add_task("bake", total=total, rate="", failed="")
        self.faces = 0
        self.failed = 0
        self._t0 = time.perf_counter()

    def start(self):
        self.progress.start()

    def stop(self):
        self.progress.stop()

    def advance(self, r):
        import time
        self.faces += (r.faces or 0) if r.status == "baked" else 0
        self.failed += r.status == "failed"
        dt = max(time.perf_counter() - self._t0, 1e-9)
        self.progress.update(self.task, advance=1, rate=f"{self.faces / dt:,.0f} faces/s",
                             failed=f"{self.failed} failed" if self.failed else "")


def _print_table(results, outdir) -> None:
    """Summary table on stdout (rich on a terminal, plain text otherwise); inputs under the
    working directory shown relative to it, as typed (the batch holds them absolute)."""
    from pathlib import Path

    from ..batch import BAKED, FAILED, UP_TO_DATE
    rows = []
    for r in results:
        skip = "" if r.skip_rate is None else f"{100 * r.skip_rate:.1f}%"
        skip_a = "" if r.skip_rate_area is None else f"{100 * r.skip_rate_area:.1f}%"
        rows.append((_shown_path(r.input), r.status, "" if r.faces is None else str(r.faces),
                     "" if r.faces_normalize is None else str(r.faces_normalize), skip, skip_a,
                     f"{r.seconds:.2f}"))
    head = ("input", "status", "faces", "normalize", "skip", "skip(area)", "s")
    if any(r.faces_tier is not None for r in results):       # a bake with classes
        head += ("classes",)
        rows = [row + (_classes_cell(r),) for row, r in zip(rows, results)]
    count = {s: sum(r.status == s for r in results) for s in (BAKED, UP_TO_DATE, FAILED)}
    tail = (f"{len(results)} file(s): {count[BAKED]} baked, {count[UP_TO_DATE]} up to date, "
            f"{count[FAILED]} failed; summary: {Path(outdir) / 'summary.json'}")
    if sys.stdout.isatty():
        from rich.console import Console
        from rich.table import Table
        t = Table(*head)
        for row in rows:
            t.add_row(*row)
        c = Console()
        c.print(t)
        c.print(tail, markup=False, highlight=False)
        return
    widths = [max(len(h), *(len(row[i]) for row in rows)) if rows else len(h)
              for i, h in enumerate(head)]
    click.echo("  ".join(h.ljust(w) for h, w in zip(head, widths)))
    for row in rows:
        click.echo("  ".join(c.ljust(w) for c, w in zip(row, widths)))
    click.echo(tail)


def _classes_cell(r) -> str:
    """``none 98.3% newton 1.6% exact 0.0%``: the class shares of a bake with classes."""
    shares = r.tier_shares
    if shares is None:
        return ""
    return " ".join(f"{m} {100 * v:.1f}%" for m, v in shares.items())


def _shown_path(path: str) -> str:
    """``path`` relative to the working directory where it lies under it, else as it is."""
    import os
    try:
        rel = os.path.relpath(path)
    except ValueError:                     # another drive, or a URL-like string
        return path
    return path if rel.startswith(os.pardir) or "://" in path else rel
