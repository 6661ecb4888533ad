"""The ``meshtool`` command line: a thin shell over the Python API.

Subcommands live in one module each and are imported only when invoked, so that
``meshtool --help`` does not import numba, pymeshlab or matplotlib.
Exit codes: 0 success, 1 some inputs failed, 2 usage error.
"""

from __future__ import annotations

import importlib
import os
import sys

import click

#: subcommand name -> (module, attribute, one-line help shown by ``meshtool --help``)
COMMANDS = {
    "info": ("meshtool.cli.info", "command", "Load meshes, compute normals and criteria, print a per-face summary."),
    "bake": ("meshtool.cli.bake", "command", "Compute per-face normalize flags and write them into PLY / glTF."),
    "lod": ("meshtool.cli.lod", "command", "Statistics of skip rate over a chain of LOD levels (JSON)."),
    "report": ("meshtool.cli.report", "command", "HTML + JSON report of skip rate against mesh density."),
    "verify": ("meshtool.cli.verify", "command", "Check that baked flags still hold for the normals a file holds now (after any tool)."),
    "render": ("meshtool.cli.render", "command", "Render a mesh with a normalization method (software, or OpenGL); compare errors."),
    "bench": ("meshtool.cli.bench", "command", "Benchmarks: kernels, bake, shading (print figures, write JSON)."),
    "warmup": ("meshtool.cli.warmup", "command", "Compile the kernels of bake, lod, report and render into numba's cache."),
}


class LazyGroup(click.Group):
    """A click group whose subcommands are imported on first use."""

    def list_commands(self, ctx):
        return list(COMMANDS)

    def get_command(self, ctx, name):
        if name not in COMMANDS:
            return None
        module, attr, _ = COMMANDS[name]
        try:
            return getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:  # a command not built yet
            @click.command(name=name, help=COMMANDS[name][2])
            def _missing():
                raise click.UsageError(f"command {name!r} is not available: {exc}")
            return _missing

    def format_commands(self, ctx, formatter):
        rows = [(name, COMMANDS[name][2]) for name in COMMANDS]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="meshtool")
def cli():
    """meshtool: per-face flags for skipping normal renormalization in Phong shading.

    See README.md and docs/ for the method (Romanyuk & Obidnyk, 2012) and the file schema.
    """


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """A Python warning raised outside a file's work, as one ``warning:`` line (once each)."""
    text = f"warning: {category.__name__}: {' '.join(str(message).split())}"
    if text not in _SHOWN:
        _SHOWN.add(text)
        click.echo(text, err=True)


_SHOWN: set = set()


def entry() -> None:
    """The ``meshtool`` program (console script and ``python -m meshtool``): :func:`main`,
    then the process ends without the interpreter's teardown.

    Freeing every object one by one at exit, numba's compiled kernels and LLVM's modules
    among them, took 0.13 s of a 0.50 s bake of ``data/default.ply`` (0.09 s after a 21M-face
    bake) and does nothing a process needs: the ``atexit`` handlers run and the standard
    streams are flushed here first, every output is already written, fsynced and renamed.
    In-process callers (tests, scripts) use :func:`main`, which returns.
    """
    rc = main()
    import atexit
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):   # a closed pipe: nothing more can reach it
            pass
    os._exit(rc)


def main(argv=None) -> int:
    """Run the CLI; returns the exit code (0 ok, 1 some inputs failed, 2 usage error).

    No raw Python warning reaches the terminal: those of a file's work are that file's
    warnings (one line per file), any other is one ``warning:`` line; ``-q`` silences them.
    """
    import warnings

    from ..resources import BLAS_SINGLE_THREAD
    for var, value in BLAS_SINGLE_THREAD.items():   # before numpy is imported
        os.environ.setdefault(var, value)
    args = sys.argv[1:] if argv is None else list(argv)
    with warnings.catch_warnings():
        if "-q" in args or "--quiet" in args:
            warnings.simplefilter("ignore")
        warnings.showwarning = _one_line_warning
        return _run(args)


def _run(argv) -> int:
    try:
        rv = cli.main(args=argv, prog_name="meshtool", standalone_mode=False)
    except click.exceptions.Exit as exc:
        return int(exc.exit_code)
    except click.ClickException as exc:
        exc.show()
        return 2 if isinstance(exc, click.UsageError) else 1
    except click.Abort:
        # exiting anyway: another Ctrl-C must not interrupt the interpreter's shutdown
        # (joining pool threads) with a KeyboardInterrupt traceback
        import signal
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        click.echo("aborted", err=True)
        return 130
    return int(rv or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
