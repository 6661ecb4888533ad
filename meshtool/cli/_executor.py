"""The ``--executor`` / ``--scheduler`` options shared by ``bake`` and ``lod``."""

from __future__ import annotations

import contextlib

import click

__all__ = ["executor_options", "open_executor"]


def executor_options(f):
    """Add ``--executor local|dask`` and ``--scheduler ADDRESS`` to a command."""
    f = click.option("--scheduler", default=None, metavar="ADDRESS",
                     help="With --executor dask: a running Dask scheduler (tcp://HOST:8786 or "
                          "a scheduler file); without it a LocalCluster of --jobs workers is "
                          "started for the run.")(f)
    f = click.option("--executor", type=click.Choice(["local", "dask"]), default="local",
                     show_default=True,
                     help="local: this machine's process pool; dask: one task per file (small "
                          "files grouped) on a Dask cluster.")(f)
    return f


@contextlib.contextmanager
def open_executor(executor: str, scheduler: str | None, jobs: int | None, quiet: bool):
    """Yield the executor for ``bake_files`` / ``lod_statistics_files`` (None = local).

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
