"""``meshtool lod``: skip-rate statistics over a chain of LOD levels, written as JSON."""

from __future__ import annotations

from fractions import Fraction

import click

from ._executor import executor_options, open_executor

__all__ = ["command", "chain_options", "chain_kwargs", "float_list", "int_list", "str_list"]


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
                     help="Error budgets (relative diffuse error), comma separated."),
        click.option("--criteria", default="eta,eta-quadratic,eta-linear,bound",
                     show_default=True, help="Criteria to measure, comma separated."),
        click.option("--normals", type=click.Choice(["angle", "area", "uniform", "auto"]),
                     default="angle", show_default=True,
                     help="Normal method, the same for every level."),
        click.option("--crease-angle-deg", type=float, default=None,
                     help="Split corner normals at edges sharper than this (degrees)."),
        click.option("--max-refined-faces", type=int, default=4_000_000, show_default=True,
                     help="Refined levels predicted above this face count are not made."),
    ]
    for option in reversed(options):
        f = option(f)
    return f


def chain_kwargs(ratios, refine, thresholds, criteria, normals, crease_angle_deg,
                 max_refined_faces) -> dict:
    """The :func:`chain_options` values as keyword arguments of :func:`meshtool.lod.lod_statistics`."""
    return dict(ratios=float_list(ratios, "--ratios"), refine=int_list(refine, "--refine"),
                thresholds=float_list(thresholds, "--thresholds"),
                criteria=str_list(criteria), normals=normals, crease_angle_deg=crease_angle_deg,
                max_refined_faces=max_refined_faces)


@click.command(name="lod")
@click.argument("inputs", nargs=-1, required=True, type=click.Path())
@chain_options
@click.option("--json", "json_out", type=click.Path(dir_okay=False), required=True,
              help="Output JSON file (written atomically).")
@executor_options
def command(inputs, ratios, refine, thresholds, criteria, normals, crease_angle_deg,
            max_refined_faces, json_out, executor, scheduler):
    """Statistics of skip rate over a chain of LOD levels (JSON).

    INPUT... are mesh files or folders (searched recursively). Exit code 1 when some inputs
    failed (they are listed in the JSON with their reason).
    """
    from ..errors import BadParameterError
    from ..lod import lod_statistics_files
    from ..report.atomic import write_json_atomic
    from ..report.data import lod_document

    opts = chain_kwargs(ratios, refine, thresholds, criteria, normals, crease_angle_deg,
                        max_refined_faces)
    try:
        with open_executor(executor, scheduler, None, quiet=False) as pool:
            records = lod_statistics_files(inputs, executor=pool, **opts)
    except BadParameterError as exc:
        raise click.BadParameter(str(exc)) from exc
    doc = lod_document(records, opts)
    try:
        write_json_atomic(json_out, doc)
    except OSError as exc:
        raise click.ClickException(f"{json_out}: cannot write: {exc.strerror or exc}") from exc
    failed = [r for r in records if r.error]
    for r in records:
        if r.error:
            click.echo(f"FAILED {r.error}", err=True)
        else:
            lv = ", ".join(f"{s.name}:{s.faces}" for s in r.levels)
            click.echo(f"{r.path}: {len(r.levels)} levels ({lv})")
    click.echo(f"wrote {json_out} ({len(records) - len(failed)} meshes, {len(failed)} failed)")
    return 1 if failed else 0
