"""``meshtool verify PATH...``: do a baked file's skip flags still hold for its normals?

A thin shell over :func:`meshtool.verify.verify_files` (and :func:`~meshtool.verify.fix_files`
with ``--fix``). One line per file on stdout; a file that cannot be verified is one line
``error: PATH: reason`` on stderr, and the batch goes on.

Exit codes: 0 every file safe, 1 some file has unsafe skip faces, faces without a flag, or
could not be verified (or no file was found), 2 usage error.
"""

from __future__ import annotations

import json

import click

from ..criteria import CRITERIA
from ._options import batch_options, echo_error, echo_warnings, open_executor, threshold_option


def _bound(x) -> str:
    if x is None:
        return "-"
    if x != x or x == float("inf"):
        return "undefined"
    return f"{x:.3g}" if abs(x) >= 1e-3 else f"{x:.2e}"


def format_record(r) -> str:
    """The line ``verify`` prints for one :class:`~meshtool.verify.VerifyRecord`."""
    verdict = "safe" if r.safe else ("UNSAFE" if r.unsafe else "MISSING FLAGS")
    changed = {None: "no checksum", True: "geometry changed since the bake",
               False: "geometry as baked"}[r.geometry_changed]
    extra = f" ({r.unsafe_transform:,} under a non-similarity transform)" \
        if r.unsafe_transform else ""
    if r.unsafe_specular:
        extra += f" ({r.unsafe_specular:,} under a highlight, specular error over budget)"
    return (f"{r.path}: {verdict}: {r.faces:,} faces, {r.flagged:,} flagged "
            f"({r.faces_skip:,} skip), {r.unsafe:,} unsafe{extra}, {r.missing:,} missing; "
            f"worst {r.criterion} of skip faces {_bound(r.worst_bound)} "
            f"(threshold {r.threshold:g}, {r.threshold_source}); {changed}")


def _write_json(path, records, fixed=None) -> None:
    from ..io.atomic import atomic_write_bytes
    doc = {"schema": "meshtool-verify/1", "files": [r.to_json() for r in records]}
    if fixed is not None:
        doc["fixed"] = [r.to_json() for r in fixed]
    atomic_write_bytes(path, (json.dumps(doc, indent=2, allow_nan=False) + "\n").encode())


@click.command(name="verify")
@click.argument("paths", nargs=-1, required=True, type=click.Path())
@threshold_option(help="A skip face is unsafe where its criterion exceeds T [default: the "
                       "threshold in the file's bake record, else 0.005].")
@click.option("--criterion", type=click.Choice(list(CRITERIA)), default="bound",
              show_default=True,
              help="Value checked per skip face, from the normals as stored (dequantized, not "
                   "made unit); bound = the exact worst relative diffuse error.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), default=None,
              metavar="FILE", help="Also write every verdict (and --fix's) to FILE as JSON.")
@click.option("--fix", is_flag=True,
              help="Re-bake the files that are not safe into -o OUT (the normal bake, "
                   "everything in the file kept, with the parameters of its record), then "
                   "verify the outputs.")
@click.option("-o", "--output", type=click.Path(file_okay=False), default=None,
              help="With --fix: the output folder of the re-baked files.")
@click.option("--scene", "scene", type=click.Path(dir_okay=False), default=None,
              metavar="FILE", help="Scene file (bake --scene's): also count skip faces under a "
                                   "possible highlight whose specular error is over the "
                                   "scene's budget; --fix re-bakes with it.")
@batch_options
def command(paths, threshold, criterion, json_path, fix, output, scene, jobs, executor,
            scheduler, quiet, verbose):
    """Check that the skip flags of baked files still hold for the normals they hold.

    PATH: baked files (PLY; glTF/GLB in split, portable or feature-ID layout; OpenUSD) or
    folders (searched recursively), as meshtool wrote them or as any tool left them since.
    """
    from ..batch import FAILED, NoInputError
    from ..errors import BadParameterError, MeshtoolError
    from ..verify import fix_files, verify_files

    if fix and output is None:
        raise click.UsageError("--fix needs -o/--output (the folder of the re-baked files)")
    if output is not None and not fix:
        raise click.UsageError("-o/--output is only used with --fix")

    def on_record(r):
        if r.error:
            echo_error(r.error)
        else:
            echo_warnings(r.path, r.warnings, verbose=verbose, quiet=quiet)
            if not quiet or not r.safe:
                click.echo(format_record(r))

    fixed = None
    try:
        with open_executor(executor, scheduler, jobs, quiet) as pool:
            records = verify_files(paths, threshold=threshold, criterion=criterion, jobs=jobs,
                                   executor=pool, progress=on_record, scene=scene)
            if fix:
                baked = fix_files(records, output, jobs=jobs, executor=pool, threshold=threshold,
                                  progress=lambda r: r.status == FAILED and echo_error(r.error),
                                  scene=scene)
                done = [r.output for r in baked if r.status != FAILED and r.output]
                if not quiet:
                    click.echo(f"fixed: {len(done)} of {len(baked)} file(s) re-baked into "
                               f"{output}" if baked else "fixed: every file is safe already")
                fixed = verify_files(done, threshold=threshold, criterion=criterion,
                                     jobs=jobs, executor=pool, progress=on_record,
                                     scene=scene) if done else []
                fixed += [_failed(r) for r in baked if r.status == FAILED]
    except NoInputError as exc:
        raise click.ClickException(str(exc)) from None
    except BadParameterError as exc:
        raise click.UsageError(str(exc)) from None
    except MeshtoolError as exc:
        raise click.ClickException(str(exc)) from None
    if json_path:
        _write_json(json_path, records, fixed)
    final = fixed if fix else records
    click.get_current_context().exit(0 if all(r.safe for r in final) else 1)


def _failed(result):
    from ..verify import VerifyRecord
    return VerifyRecord(path=result.input, error=result.error)
