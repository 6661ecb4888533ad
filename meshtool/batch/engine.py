"""The one executor path of every batch command: run a per-file function over files.

    results = run_files(task, items, jobs=2)                 # the local pool
    results = run_files(task, items, executor=dask_client)   # any executor

``task(item)`` is a module-level function (it is pickled to the workers) that never raises for
a bad file: it returns a record with the error. The engine runs it in this process
(``jobs=1``), on :class:`meshtool.executors.LocalPool` (``jobs=N``) or on ``executor``,
always through :func:`meshtool.executors.run_tasks` (a task whose worker died is rerun alone),
captures the Python warnings each file raises into that file's warnings (none reaches the
terminal), calls ``progress`` as each file completes, and returns the records in input order.
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from collections.abc import Callable, Sequence

from .results import merge_warnings, one_line

__all__ = ["run_files", "group_by_size", "largest_first", "SMALL_FILE_BYTES", "GROUP_BYTES", "GROUP_FILES",
           "default_jobs"]

#: Executor tasks: files under SMALL_FILE_BYTES are grouped, up to GROUP_BYTES and GROUP_FILES
#: per task, so that a library of tiny meshes does not pay the per-task cost per file.
SMALL_FILE_BYTES = 1 << 20
GROUP_BYTES = 8 << 20
GROUP_FILES = 32

#: With ``jobs`` not given, inputs smaller than this in all run in this process: starting
#: worker processes (a fork server, imports, numba's set-up: about 2 s) costs more than the
#: work of a few small files.
IN_PROCESS_BYTES = 4 << 20

#: Modules a local pool's fork server imports once (its workers fork from it).
PRELOAD = ["meshtool.batch", "meshtool.pipeline", "meshtool.loading", "meshtool.guard",
           "meshtool.io.ply_write", "meshtool.kernels.bake_stats"]


def default_jobs() -> int:
    """``jobs`` when not given: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _warning_text(w) -> str:
    """A captured Python warning as one line: ``"RuntimeWarning: invalid value ..."``."""
    return f"{w.category.__name__}: {one_line(w.message)}"


def _call(task: Callable, item):
    """``task(item)`` with the Python warnings it raises captured: ``(record, [lines])``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        record = task(item)
    return record, [_warning_text(w) for w in caught]


def _run_group(payload) -> list:
    """One task on a worker: ``(task, items, threads)`` -> ``[(record, warnings), ...]``.

    ``threads`` compute threads for the compiled kernels (None: as the worker is set up).
    """
    task, items, threads = payload
    if threads is None:
        return [_call(task, it) for it in items]
    from ..kernels.jit import num_threads
    with num_threads(threads):
        return [_call(task, it) for it in items]


def with_warnings(record, lines):
    """``record`` with Python warnings added to its ``warnings`` (merged, counted)."""
    if not lines:
        return record
    if dataclasses.is_dataclass(record) and hasattr(record, "warnings"):
        return dataclasses.replace(record, warnings=merge_warnings((*record.warnings, *lines)))
    return record


def largest_first(items: Sequence, size_of: Callable | None) -> list[int]:
    """Indices of ``items`` by decreasing size (stable): the longest files start first, so
    that a pool's workers finish together (no large file left alone at the end)."""
    if size_of is None:
        return list(range(len(items)))
    sizes = [size_of(it) or 0 for it in items]
    return sorted(range(len(items)), key=lambda i: -sizes[i])


def group_by_size(items: Sequence, size_of: Callable) -> list[list[int]]:
    """Indices of ``items`` split into tasks: one per large file, groups of small files;
    largest first.

    ``size_of(item)`` is its size in bytes (None when unknown: the task reports the error).
    """
    tasks, group, group_bytes = [], [], 0
    for i in largest_first(items, size_of):
        size = size_of(items[i])
        if size is None:
            size = SMALL_FILE_BYTES
        if size >= SMALL_FILE_BYTES:
            tasks.append([i])
            continue
        if group and (group_bytes + size > GROUP_BYTES or len(group) >= GROUP_FILES):
            tasks.append(group)
            group, group_bytes = [], 0
        group.append(i)
        group_bytes += size
    if group:
        tasks.append(group)
    return tasks


def run_files(task: Callable, items: Sequence, *, jobs: int | None = None, executor=None,
              progress: Callable | None = None, failed: Callable | None = None,
              size_of: Callable | None = None, attach: Callable = with_warnings,
              key_prefix: str = "meshtool", preload=PRELOAD) -> list:
    """Run ``task`` over ``items``; the records in input order.

    Parameters
    ----------
    task : callable
        ``task(item) -> record``, module-level, never raising for a bad file.
    items : sequence
        Picklable (sent to the workers).
    jobs : int, optional
        Without ``executor``: 1 = in this process, N = a local pool of N worker processes
        (default: :func:`default_jobs`, except inputs under :data:`IN_PROCESS_BYTES` in all,
        which run in this process); ``--jobs N`` means N cores in all, so the compiled
        kernels get ``N // workers`` threads each.
    executor : concurrent.futures.Executor or distributed.Client, optional
        Run the tasks there (small files grouped when ``size_of`` is given).
    progress : callable, optional
        ``progress(record)`` in this process as each file completes.
    failed : callable, optional
        ``failed(item, reason) -> record`` for an item whose task failed as a whole on every
        try (its worker died); default: raise.
    size_of : callable, optional
        ``size_of(item) -> bytes or None``: the largest files start first, and small files
        are grouped into one task on an executor.
    attach : callable
        ``attach(record, warning_lines) -> record``: how captured warnings join a record.
    key_prefix : str
        Dask task keys (the dashboard).
    preload : list of str
        Modules the local pool's fork server imports once.
    """
    from ..executors import LocalPool, run_tasks, task_error
    items = list(items)
    results: list = [None] * len(items)

    def done(i, record, lines):
        results[i] = attach(record, lines)
        if progress is not None:
            progress(results[i])

    n_jobs = int(jobs) if jobs else default_jobs()
    if executor is None and not jobs and size_of is not None and \
            sum(size_of(it) or 0 for it in items) < IN_PROCESS_BYTES:
        n_jobs = 1                             # a few small files: no pool is faster
    if executor is None and (n_jobs <= 1 or len(items) <= 1):
        from ..kernels.jit import num_threads
        with num_threads(n_jobs):              # --jobs N = N cores in all, kernels too
            for i, it in enumerate(items):
                record, lines = _call(task, it)
                done(i, record, lines)
        return results

    def submit_all(ex, groups, threads):
        payload = [(task, tuple(items[i] for i in g), threads) for g in groups]
        split = (lambda p: [(p[0], (it,), p[2]) for it in p[1]])
        for k, part, ok, value in run_tasks(ex, _run_group, payload, key_prefix=key_prefix,
                                            split=split):
            members = groups[k] if part is None else [groups[k][part]]
            for n, i in enumerate(members):
                if ok:
                    done(i, *value[n])
                elif failed is None:
                    raise value
                else:
                    done(i, failed(items[i], task_error(value)), [])

    if executor is not None:
        groups = (group_by_size(items, size_of) if size_of is not None
                  else [[i] for i in range(len(items))])
        submit_all(executor, groups, 1)        # the executor's workers are the parallelism
        return results
    n_workers = min(n_jobs, len(items))
    with LocalPool(n_workers, threads=max(1, n_jobs // n_workers), preload=preload) as pool:
        submit_all(pool, [[i] for i in largest_first(items, size_of)], None)
    return results
