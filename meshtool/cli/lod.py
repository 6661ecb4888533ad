"""``meshtool lod``: skip-rate statistics over a chain of LOD levels, written as JSON."""

from __future__ import annotations

from fractions import Fraction

import click

from ._options import batch_options, echo_error, echo_warnings, normals_options, \
    open_executor, output_option, parse_tiers

__all__ = ["command", "chain_options", "chain_kwargs", "float_list", "int_list", "str_list",
           "file_line", "file_progress"]


def _items(text: str):
    text = (text or "").strip()
    if text.lower() in ("", "none"):
        return []
    return [t.strip() for t in text.split(",") if t.strip()]


def float_list(text: str, name: str) -> tuple[float, ...]:
    """``"1/2, 0.25"`` -> ``(0.5, 0.25)``; fractions allowed."""
    out = []
    for t in _items(text):
        try:
            out.append(float(Fraction(t)))
        except (ValueError, ZeroDivisionError):
            raise click.BadParameter(f"not a number: {t!r}", param_hint=name) from None
    return tuple(out)


def int_list(text: str, name: str) -> tuple[int, ...]:
    """``"1,2"`` -> ``(1, 2)``."""
    out = []
    for t in _items(text):
        try:
            out.append(int(t))
        except ValueError:
            raise click.BadParameter(f"not an integer: {t!r}", param_hint=name) from None
    return tuple(out)


def str_list(text: str) -> tuple[str, ...]:
    """``"eta,bound"`` -> ``("eta", "bound")``."""
    return tuple(_items(text))


def chain_options(f):
    """The LOD chain and statistics options shared by ``lod`` and ``report``."""
    options = [
        click.option("--ratios", default="1/2,1/4,1/8,1/16,1/32", show_default=True,
                     help="Face ratios of the simplified levels, comma separated ('' for none)."),
        click.option("--refine", default="1,2", show_default=True,
                     help="Loop subdivision steps of the refined levels, comma separated "
                          "('' for none)."),
        click.option("--thresholds", default="0.001,0.0025,0.005,0.01,0.02", show_default=True,
                     help="Error budgets (relative diffuse error, each in [0, 1]), comma "
                          "separated."),
        click.option("--criteria", default="eta,eta-quadratic,eta-linear,bound",
                     show_default=True, help="Criteria to measure, comma separated."),
        click.option("--max-refined-faces", type=int, default=4_000_000, show_default=True,
                     help="Refined levels predicted above this face count are not made."),
        click.option("--tiers", "tiers", default=None, metavar="METHODS",
                     help="Also give, per level, criterion and threshold, the shares of the "
                          "normalization classes the bake gives (as bake --tiers, e.g. "
                          "none,newton,exact) next to the skip rate [default: none]."),
    ]
    for option in reversed(options):
        f = option(f)
    return normals_options(f)


def chain_kwargs(ratios, refine, thresholds, criteria, normals, crease_angle_deg,
                 max_refined_faces, tiers=None) -> dict:
    """The :func:`chain_options` values as keyword arguments of :func:`meshtool.lod.lod_statistics`."""
    out = dict(ratios=float_list(ratios, "--ratios"), refine=int_list(refine, "--refine"),
               thresholds=float_list(thresholds, "--thresholds"),
               criteria=str_list(criteria), normals=normals, crease_angle_deg=crease_angle_deg,
               max_refined_faces=max_refined_faces)
    if tiers is not None:             # --tiers: the class shares (the JSON says so)
        out["tiers"] = parse_tiers(tiers)
    return out


def file_line(rec) -> str:
    """One line per mesh of lod and report."""
    if rec.error:
        return rec.error
    lv = ", ".join(f"{s.name}:{s.faces}" for s in rec.levels)
    return f"{rec.path}: {len(rec.levels)} levels ({lv}), {sum(rec.seconds.values()):.1f} s"


def file_progress(verbose: bool, quiet: bool):
    """``progress(i, n, record)`` of lod and report: an error, the warnings, ``[i/n] ...``."""
    def progress(i, n, rec):
        if rec.error:
            echo_error(rec.error)
            return
        echo_warnings(rec.path, rec.warnings, verbose=verbose, quiet=quiet)
        if not quiet:
            click.echo(f"[{i}/{n}] {file_line(rec)}", err=True)
    return progress


@click.command(name="lod")
@click.argument("inputs", nargs=-1, required=True, type=click.Path())
@output_option("Output JSON file (written atomically).", folder=False, aliases=("--json",))
@chain_options
@batch_options
def command(inputs, output, ratios, refine, thresholds, criteria, normals, crease_angle_deg,
            max_refined_faces, tiers, jobs, executor, scheduler, quiet, verbose):
    """Statistics of skip rate over a chain of LOD levels (JSON).

    INPUT... are mesh files or folders (searched recursively). Exit code 1 when some inputs
    failed (they are listed in the JSON with their reason) or no mesh file was found.
    """
    from ..batch import NoInputError
    from ..errors import BadParameterError
    from ..lod import lod_statistics_files
    from ..report.atomic import write_json_atomic
    from ..report.data import lod_document

    opts = chain_kwargs(ratios, refine, thresholds, criteria, normals, crease_angle_deg,
                        max_refined_faces, tiers)

    try:
        with open_executor(executor, scheduler, jobs, quiet) as pool:
            records = lod_statistics_files(inputs, jobs=jobs, executor=pool,
                                           progress=file_progress(verbose, quiet), **opts)
    except NoInputError as exc:
        raise click.ClickException(str(exc)) from None
    except BadParameterError as exc:
        raise click.BadParameter(str(exc)) from None
    doc = lod_document(records, opts)
    try:
        write_json_atomic(output, doc)
    except OSError as exc:
        raise click.ClickException(f"{output}: cannot write: {exc.strerror or exc}") from exc
    failed = [r for r in records if r.error]
    if not quiet:
        for r in records:
            if not r.error:
                click.echo(file_line(r))
        click.echo(f"wrote {output} ({len(records) - len(failed)} meshes, {len(failed)} failed)")
    return 1 if failed else 0
