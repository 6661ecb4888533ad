"""One vocabulary for every batch command: the shared options, their parsing, and the lines
a batch prints (errors, warnings) in command-line terms.

``-o/--output``, ``--normals``, ``--crease-angle``, ``--threshold``, ``-j/--jobs``,
``-q/--quiet``, ``--executor``, ``--scheduler`` mean the same thing in bake, lod, report and
info. Old spellings (``--out``, ``--crease-angle-deg``, ``lod --json``) stay accepted as
hidden aliases.
"""

from __future__ import annotations

import contextlib
import re

import click

__all__ = ["AliasOption", "output_option", "normals_options", "batch_options",
           "threshold_option", "open_executor", "ThresholdType", "CreaseAngleType",
           "cli_terms", "echo_error", "echo_warnings", "NORMALS_HELP"]

#: What ``--normals`` says in every command.
NORMALS_HELP = ("auto: the file's normals where it has usable ones, else computed (angle "
                "weighting, split at --crease-angle); file: the file's normals (an error "
                "without); area, angle, uniform: computed with that weighting.")


class AliasOption(click.Option):
    """A click option whose ``hidden_aliases`` work but are not shown in ``--help``."""

    def __init__(self, *args, hidden_aliases=(), **kwargs):
        self.hidden_aliases = tuple(hidden_aliases)
        super().__init__(*args, **kwargs)

    def get_help_record(self, ctx):
        saved = self.opts
        self.opts = [o for o in self.opts if o not in self.hidden_aliases]
        try:
            return super().get_help_record(ctx)
        finally:
            self.opts = saved


class ThresholdType(click.ParamType):
    """A threshold: a finite number in [0, 1] (a relative error)."""

    name = "T"

    def convert(self, value, param, ctx):
        from ..errors import BadParameterError
        from ..guard import check_threshold
        if isinstance(value, float):
            text = value
        else:
            try:
                text = float(str(value).strip())
            except ValueError:
                self.fail(f"must be a number in [0, 1], got {value!r}", param, ctx)
        try:
            return check_threshold(text, "the threshold")
        except BadParameterError as exc:
            self.fail(exc.message, param, ctx)


class CreaseAngleType(click.ParamType):
    """``auto``, ``none`` or degrees in (0, 180]."""

    name = "DEG|auto|none"

    def convert(self, value, param, ctx):
        from ..errors import BadParameterError
        from ..normals import check_crease_angle
        try:
            return check_crease_angle(value if not isinstance(value, str) else value.strip())
        except BadParameterError as exc:
            self.fail(exc.message, param, ctx)


def output_option(help: str, *, folder: bool, aliases=()):
    """``-o/--output`` (required), with old spellings as hidden aliases."""
    kind = click.Path(file_okay=not folder, dir_okay=folder)
    return click.option("-o", "--output", *aliases, "output", cls=AliasOption,
                        hidden_aliases=aliases, type=kind, required=True, help=help)


def normals_options(f):
    """``--normals`` and ``--crease-angle`` (hidden alias ``--crease-angle-deg``)."""
    from ..normals import DEFAULT_CREASE_ANGLE_DEG, NORMALS_CHOICES
    f = click.option("--crease-angle", "--crease-angle-deg", "crease_angle_deg",
                     cls=AliasOption, hidden_aliases=("--crease-angle-deg",),
                     type=CreaseAngleType(), default="auto", show_default=True,
                     help=f"Split computed normals at edges sharper than DEG degrees. auto: "
                          f"{DEFAULT_CREASE_ANGLE_DEG:g} where normals are computed because the "
                          "file has none (not glTF), else no split; none: never split.")(f)
    f = click.option("--normals", type=click.Choice(list(NORMALS_CHOICES)), default="auto",
                     show_default=True, help=NORMALS_HELP)(f)
    return f


def threshold_option(default=None, help: str | None = None):
    """``--threshold T``: a finite number in [0, 1]."""
    return click.option("--threshold", type=ThresholdType(), default=default, metavar="T",
                        show_default=default is not None,
                        help=help or "A face may skip normalization where its criterion is at "
                                     "most T (a number in [0, 1]).")


def batch_options(f):
    """``-j/--jobs``, ``--executor``, ``--scheduler``, ``-q/--quiet`` and ``-v/--verbose``."""
    f = click.option("-v", "--verbose", is_flag=True,
                     help="Print every warning and the traceback of internal errors.")(f)
    f = click.option("-q", "--quiet", is_flag=True, help="Print errors only.")(f)
    f = click.option("--scheduler", default=None, metavar="ADDRESS",
                     help="With --executor dask: a running Dask scheduler (tcp://HOST:8786 or "
                          "a scheduler file); without it a LocalCluster of --jobs workers is "
                          "started for the run.")(f)
    f = click.option("--executor", type=click.Choice(["local", "dask"]), default="local",
                     show_default=True,
                     help="local: this machine's process pool; dask: one task per file (small "
                          "files grouped) on a Dask cluster.")(f)
    f = click.option("-j", "--jobs", type=click.IntRange(min=1), default=None, metavar="N",
                     help="Files in parallel: worker processes (default: the number of cores; "
                          "1 = in this process; with --executor dask and no --scheduler, the "
                          "LocalCluster's workers).")(f)
    return f


@contextlib.contextmanager
def open_executor(executor: str, scheduler: str | None, jobs: int | None, quiet: bool):
    """Yield the executor of a batch (None = the local pool).

    The Dask line (workers, scheduler, dashboard address) goes to stderr unless ``quiet``.
    """
    if executor == "local":
        if scheduler is not None:
            raise click.UsageError("--scheduler needs --executor dask")
        yield None
        return
    from ..errors import BadParameterError
    from ..executors import dask_client, describe
    with contextlib.ExitStack() as stack:
        try:
            client = stack.enter_context(dask_client(scheduler, n_workers=jobs))
        except BadParameterError as exc:
            raise click.UsageError(str(exc)) from None
        if not quiet:
            click.echo(describe(client), err=True)
        yield client


#: API spellings in messages -> the command line's (``pass normals='angle'`` -> ``--normals angle``).
_CLI_TERMS = [
    (re.compile(r"\bpass normals='(\w+)'"), r"use --normals \1"),
    (re.compile(r"\bnormals='(\w+)'"), r"--normals \1"),
    (re.compile(r"\bcrease_angle_deg=([\w.]+)"), r"--crease-angle \1"),
    (re.compile(r"\bgltf_layout='(\w+)'"), r"--gltf-layout \1"),
    (re.compile(r"\bthreshold=([\w.]+)"), r"--threshold \1"),
    (re.compile(r"\boverwrite=True\b"), "--overwrite"),
    (re.compile(r"\bjobs=1\b"), "--jobs 1"),
]


def cli_terms(text: str) -> str:
    """A message in command-line terms (API keyword arguments -> options)."""
    for pattern, repl in _CLI_TERMS:
        text = pattern.sub(repl, text)
    return text


def echo_error(message: str, console=None) -> None:
    """``error: PATH: reason`` on stderr (through a rich console when a bar is showing)."""
    line = f"error: {cli_terms(message)}"
    if console is not None:
        console.print(line, markup=False, highlight=False)
    else:
        click.echo(line, err=True)


def echo_warnings(path, warnings, *, verbose: bool = False, quiet: bool = False,
                  console=None) -> None:
    """A file's warnings: one line with a count (every one with ``verbose``), none if quiet."""
    msgs = [w for w in warnings if not str(w).startswith("Traceback")]
    if quiet or not msgs:
        return
    lines = ([f"warning: {path}: {cli_terms(w)}" for w in msgs] if verbose else
             [f"warning: {path}: {len(msgs)} warning(s): {cli_terms(msgs[0])}"
              + ("; -v shows all" if len(msgs) > 1 else "")])
    for line in lines:
        if console is not None:
            console.print(line, markup=False, highlight=False)
        else:
            click.echo(line, err=True)


def parse_tiers(text):
    """``--tiers METHODS``: the checked method names (None without the option); a usage
    error names the bad method (:func:`meshtool.kernels.tiers.check_methods`)."""
    if text is None:
        return None
    from ..errors import BadParameterError
    from ..kernels.tiers import check_methods
    try:
        return check_methods([x.strip() for x in text.split(",") if x.strip()])
    except BadParameterError as exc:
        raise click.BadParameter(str(exc), param_hint="'--tiers'") from None
