"""Where a batch's per-file work runs: here, the local process pool, or any executor.

:func:`meshtool.bake_files` and :func:`meshtool.lod_statistics_files` run the same per-file
function wherever the work goes; only the submission differs:

- ``jobs=1``: in this process, one file after the other;
- ``jobs=N``: the local process pool (:mod:`meshtool.pipeline`);
- ``executor=``: any :class:`concurrent.futures.Executor` (a ``ThreadPoolExecutor``, a
  ``ProcessPoolExecutor``, ``distributed.Client.get_executor()``), or a ``distributed.Client``
  itself, whose tasks then carry readable keys in the Dask dashboard.

Dask (``pip install 'meshtool[dask]'``) is imported only when it is asked for.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import logging
import os
import uuid
import warnings
from collections.abc import Callable, Iterable, Iterator

from .errors import BadParameterError

__all__ = ["is_dask_client", "prepare_workers", "run_tasks", "run_unordered", "task_error",
           "dask_client", "describe"]


def is_dask_client(obj) -> bool:
    """Whether ``obj`` is a ``distributed.Client`` (without importing dask)."""
    return (type(obj).__module__.split(".")[0] == "distributed"
            and hasattr(obj, "scheduler_info") and hasattr(obj, "submit"))


def prepare_workers(executor) -> None:
    """Load, on each worker's main thread, what must not be loaded first on a task thread.

    pymeshlab (Qt inside) first imported on a thread other than the main one corrupts the
    heap at process exit. A Dask client (or ``Client.get_executor()``) gets a worker plugin
    (:mod:`meshtool._dask_plugin`); a thread pool in this process gets the import here.
    """
    client = executor if is_dask_client(executor) else getattr(executor, "_client", None)
    if client is not None and is_dask_client(client):
        from ._dask_plugin import MainThreadImports
        client.register_plugin(MainThreadImports())
    elif isinstance(executor, cf.ThreadPoolExecutor):
        with contextlib.suppress(ImportError):
            import pymeshlab  # noqa: F401


def run_unordered(executor, fn: Callable, items: Iterable, *,
                  key_prefix: str = "meshtool") -> Iterator[tuple[int, bool, object]]:
    """Run ``fn(item)`` for every item on ``executor``; yield results as they complete.

    Parameters
    ----------
    executor : concurrent.futures.Executor or distributed.Client
    fn : callable
        A module-level function (it is pickled to the workers).
    items : iterable
    key_prefix : str
        Dask task keys are ``{key_prefix}-{index}-{run}`` (what the dashboard shows).

    Yields
    ------
    (index, ok, value)
        ``value`` is ``fn(items[index])`` when ``ok``, else the exception the task ended with
        (for Dask, ``KilledWorker`` once the task's workers died more often than
        ``distributed.scheduler.allowed-failures`` allows).

    Notes
    -----
    When the consumer stops early (an exception, Ctrl-C), the tasks that have not finished
    are cancelled.
    """
    items = list(items)
    if is_dask_client(executor):
        from distributed import as_completed
        run = uuid.uuid4().hex[:8]
        futs = {executor.submit(fn, it, key=f"{key_prefix}-{i}-{run}", pure=False): i
                for i, it in enumerate(items)}
        completed = as_completed(list(futs))

        def cancel():
            executor.cancel([f for f in futs if not f.done()])
    else:
        futs = {executor.submit(fn, it): i for i, it in enumerate(items)}
        completed = cf.as_completed(futs)

        def cancel():
            for f in futs:
                f.cancel()
    done = False
    try:
        for fut in completed:
            i = futs[fut]
            try:
                value, ok = fut.result(), True
            except Exception as exc:  # noqa: BLE001 - a task's failure is data for the caller
                value, ok = exc, False
            if hasattr(fut, "release"):        # Dask: let the cluster forget the result
                fut.release()
            yield i, ok, value
        done = True
    finally:
        if not done:
            with contextlib.suppress(Exception):
                cancel()


def run_tasks(executor, fn: Callable, items: Iterable, *, key_prefix: str = "meshtool",
              split: Callable | None = None) -> Iterator[tuple[int, int | None, bool, object]]:
    """A batch's tasks: :func:`run_unordered`, then each task that failed as a whole, again.

    The workers are prepared once (:func:`prepare_workers`). A task that failed (for Dask:
    ``KilledWorker``, its workers died on every try) is run again after all the others, alone
    and one at a time, in the parts ``split(item)`` (default: the item itself): Dask counts a
    worker's death also against the tasks that were only waiting on it, and a task may hold
    several files, of which one may be the bad one.

    Yields
    ------
    (index, part, ok, value)
        ``part`` is None for a result of the first run, else the position of the rerun part
        in ``split(items[index])``; ``ok`` and ``value`` as in :func:`run_unordered` (a part
        that fails alone too is yielded with ``ok`` False).
    """
    items = list(items)
    prepare_workers(executor)
    failed = []
    for i, ok, value in run_unordered(executor, fn, items, key_prefix=key_prefix):
        if ok:
            yield i, None, True, value
        else:
            failed.append(i)
    for i in sorted(failed):
        for k, part in enumerate(split(items[i]) if split else [items[i]]):
            ((_, ok, value),) = run_unordered(executor, fn, [part],
                                              key_prefix=f"{key_prefix}-retry")
            yield i, k, ok, value


def task_error(exc: BaseException) -> str:
    """The reason a task failed as a whole, for a per-file error line."""
    name = type(exc).__name__
    if name == "KilledWorker":
        return ("the worker running it died each time (Dask KilledWorker; "
                "distributed.scheduler.allowed-failures sets the tries)")
    text = " ".join(str(exc).split())
    return f"{name}: {text}" if text else name


def describe(client) -> str:
    """One line about a Dask client: its workers, scheduler and dashboard."""
    info = client.scheduler_info()
    workers = info.get("workers", {})
    threads = sum(w.get("nthreads", 0) for w in workers.values())
    line = f"dask: {len(workers)} worker(s), {threads} thread(s) at {client.scheduler.address}"
    link = getattr(client, "dashboard_link", None) if "dashboard" in info.get("services", {}) else None
    return line + (f"; dashboard: {link}" if link else "; no dashboard (pip install bokeh)")


@contextlib.contextmanager
def _sigint_ignored():
    """SIGINT ignored while the block runs (in the main thread; elsewhere nothing changes).

    A LocalCluster's workers are processes in the terminal's process group: Ctrl-C reached
    them too and each printed a KeyboardInterrupt traceback. Started with SIGINT ignored, they
    keep it ignored (an ignored signal survives exec, and Python leaves it so); the batch
    process alone decides, and closing the cluster stops them.
    """
    import signal
    try:
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:                 # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, *, n_workers: int | None = None,
                dashboard_address: str = ":8787", timeout: float | None = None):
    """A ``distributed.Client`` for a batch: connected to ``scheduler``, or to a LocalCluster.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``) or the path of a scheduler file
        (``dask scheduler --scheduler-file``). None: start a LocalCluster for this run with
        ``n_workers`` single-threaded worker processes and close it afterwards.
    n_workers : int, optional
        LocalCluster workers (default: the CPU count).
    dashboard_address : str
        Where the LocalCluster serves its dashboard (``":0"``: any free port; the dashboard
        needs ``bokeh``).
    timeout : float, optional
        Seconds to wait for the scheduler (default: dask's ``distributed.comm.timeouts.connect``).

    Raises
    ------
    BadParameterError
        dask.distributed is not installed, or the scheduler cannot be reached.
    """
    try:
        import distributed
    except ImportError:
        raise BadParameterError("the dask executor needs dask.distributed; install it with "
                                "pip install 'meshtool[dask]'") from None
    cluster = None
    wait = {} if timeout is None else {"timeout": timeout}
    try:
        if scheduler:
            if os.path.isfile(scheduler):
                client = distributed.Client(scheduler_file=scheduler, **wait)
            else:
                client = distributed.Client(scheduler, **wait)
        else:
            with _sigint_ignored(), warnings.catch_warnings():
                # the workers spawned now keep Ctrl-C ignored; a dashboard port in use (a
                # second batch) moves to a free one, which the dask: line names anyway
                warnings.filterwarnings("ignore", message=r"Port \d+ is already in use")
                cluster = distributed.LocalCluster(
                    n_workers=max(1, int(n_workers or os.cpu_count() or 1)),
                    threads_per_worker=1, processes=True, dashboard_address=dashboard_address,
                    # meshtool reports what failed, per file; the cluster's own log only
                    # adds shutdown races (a last heartbeat to a closed scheduler)
                    silence_logs=logging.CRITICAL)
            client = distributed.Client(cluster, **wait)
    except (OSError, TimeoutError) as exc:
        if cluster is not None:
            cluster.close()
        where = scheduler or "a LocalCluster"
        raise BadParameterError(f"cannot connect to the Dask scheduler at {where}: "
                                f"{' '.join(str(exc).split()) or type(exc).__name__}") from None
    try:
        yield client
    finally:
        with contextlib.suppress(Exception):
            client.close()
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close()
