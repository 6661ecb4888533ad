"""Where a batch's per-file work runs: here, the local process pool, or any executor.

Every batch command (bake, lod, report, info) runs its per-file function through
:func:`meshtool.batch.run_files`, wherever the work goes; only the submission differs:

- ``jobs=1``: in this process, one file after the other;
- ``jobs=N``: the local process pool (:class:`LocalPool`, made here);
- ``executor=``: any :class:`concurrent.futures.Executor` (a ``ThreadPoolExecutor``, a
  ``ProcessPoolExecutor``, ``distributed.Client.get_executor()``), or a ``distributed.Client``
  itself, whose tasks then carry readable keys in the Dask dashboard.

The local pool and any executor go through the same :func:`run_tasks` (one retry mechanism).
Dask (``pip install 'meshtool[dask]'``) is imported only when it is asked for.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import logging
import os
import signal
import socket
import sys
import threading
import time
import uuid
import warnings
from collections.abc import Callable, Iterable, Iterator
from importlib.machinery import ModuleSpec

from .errors import BadParameterError

__all__ = ["is_dask_client", "prepare_workers", "run_tasks", "run_unordered", "task_error",
           "dask_client", "describe", "LocalPool", "worker_name"]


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
    if isinstance(exc, cf.process.BrokenProcessPool):
        return ("the worker process running it died each time (BrokenProcessPool: killed by a "
                "signal, e.g. by the out-of-memory killer)")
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


def worker_name() -> str:
    """Where this code runs, for an error line: the Dask worker's address, else host and pid."""
    if "distributed" in sys.modules:
        with contextlib.suppress(Exception):
            from distributed import get_worker
            return f"Dask worker {get_worker().address} on {socket.gethostname()}"
    return f"{socket.gethostname()} (pid {os.getpid()})"


# --------------------------------------------------------------------------- the local pool

def _exit_with(parent_pid: int) -> None:
    """Exit this worker (and its fork server) once the batch process is gone (e.g. kill -9):
    a killed batch must not leave workers baking on, or idle, behind it."""
    from .io.atomic import process_running

    server = os.getppid()  # the fork server that started this worker (or the batch itself)

    def watch():
        while True:
            time.sleep(0.5)
            if not process_running(parent_pid):  # gone, or a zombie nobody reaps
                # the fork server only while it is still this worker's parent: once it has
                # exited, the parent is whatever adopted the orphan (init, a subreaper such as
                # systemd --user or tini), which must never be signalled
                if server != parent_pid and os.getppid() == server:
                    with contextlib.suppress(OSError):
                        os.kill(server, signal.SIGTERM)
                os._exit(1)

    threading.Thread(target=watch, name="meshtool-parent-watch", daemon=True).start()


def _worker_init(parent_pid: int | None = None, threads: int = 1) -> None:
    """A local pool's worker process: ``threads`` compute threads (the pool is the parallelism)."""
    if parent_pid is not None:
        _exit_with(parent_pid)
    # Ctrl-C reaches the whole process group: the batch process decides (see
    # LocalPool.__exit__); a worker interrupted anywhere (inside llvmlite, say) would cut a
    # file short and print noise
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ["OMP_NUM_THREADS"] = str(threads)
    from .kernels.jit import set_num_threads
    set_num_threads(threads)


@contextlib.contextmanager
def _env_defaults(values: dict):
    """Set environment variables the user has not set, for the duration of the block."""
    added = [k for k in values if k not in os.environ]
    os.environ.update({k: values[k] for k in added})
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


@contextlib.contextmanager
def _main_not_rerun():
    """While processes start: tell multiprocessing that ``__main__`` needs no re-import.

    A worker started by ``spawn`` or ``forkserver`` runs the calling script again (as
    ``__mp_main__``) to find what was pickled from it. The local pool's tasks are meshtool
    functions and records only, so that import is never needed, and a script that calls a
    batch at its top level (no ``if __name__ == "__main__":``) would start a batch inside
    every worker. A ``__main__`` whose spec is named ``"__main__"`` is left alone by
    multiprocessing's preparation (``spawn._fixup_main_from_name``).
    """
    main = sys.modules.get("__main__")
    if main is None:
        yield
        return
    had = "__spec__" in vars(main)
    old = getattr(main, "__spec__", None)
    main.__spec__ = ModuleSpec("__main__", None)
    try:
        yield
    finally:
        if had:
            main.__spec__ = old
        else:
            with contextlib.suppress(AttributeError):
                del main.__spec__


class LocalPool(cf.Executor):
    """This machine's worker processes, as an executor that heals itself.

    Workers fork from a ``forkserver`` that has imported ``preload`` once, with single-threaded
    BLAS (unless the user set its variables), ``threads`` compute threads each, Ctrl-C ignored,
    and a watchdog that ends them when the batch process dies. When a worker dies (the
    out-of-memory killer), the pool is broken: its pending tasks fail with BrokenProcessPool,
    :func:`run_tasks` runs them again, and the next submission starts a fresh pool.

    Used as a context manager, an interrupted block (Ctrl-C) starts no more tasks and waits for
    the running ones (their outputs complete); a second Ctrl-C kills the workers at once.
    """

    def __init__(self, n_workers: int, *, threads: int = 1, preload=()):
        self.n_workers = max(1, int(n_workers))
        self.threads = max(1, int(threads))
        self.preload = list(preload)
        self._pool: cf.ProcessPoolExecutor | None = None
        self._futures: list = []

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        import multiprocessing as mp
        from .resources import BLAS_SINGLE_THREAD
        ctx = mp.get_context("forkserver")
        if self.preload:
            ctx.set_forkserver_preload(self.preload)
        with _env_defaults(BLAS_SINGLE_THREAD):
            # the fork server starts with the first process and keeps the environment it saw
            pool = cf.ProcessPoolExecutor(max_workers=self.n_workers, mp_context=ctx,
                                          initializer=_worker_init,
                                          initargs=(os.getpid(), self.threads))
        return pool

    def submit(self, fn, /, *args, **kwargs):
        if self._pool is None or getattr(self._pool, "_broken", False):
            if self._pool is not None:
                self._pool.shutdown(wait=False)
            self._pool = self._new_pool()
        from .resources import BLAS_SINGLE_THREAD
        with _main_not_rerun(), _env_defaults(BLAS_SINGLE_THREAD):
            fut = self._pool.submit(fn, *args, **kwargs)   # processes start on a submit
        self._futures.append(fut)
        return fut

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=wait, cancel_futures=cancel_futures)

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None and issubclass(exc_type, KeyboardInterrupt):
            self._stop_after_running()
            return False
        self.shutdown(wait=True)
        return False

    def _stop_after_running(self) -> None:
        """Ctrl-C: start no more tasks and wait for the running ones; a second Ctrl-C kills
        the workers at once (the temporary files they were writing stay hidden until the
        next run removes them)."""
        running = [f for f in self._futures if not f.cancel()]  # cancel() fails once started
        try:
            cf.wait(running)
        except KeyboardInterrupt:
            # the batch is being abandoned: the pool's manager and queue threads race the
            # workers killed under them (CPython gh-107219) and may print a traceback
            threading.excepthook = lambda args: None
            pool = self._pool
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                with contextlib.suppress(Exception):
                    proc.kill()
            if pool is not None:
                pool.shutdown(wait=True)   # the pool sees its workers gone, releases its queues
            raise
        self.shutdown(wait=True)
