"""The worker plugin meshtool registers on a Dask cluster (imported only with a Dask client).

pymeshlab (Qt inside) must be loaded on a process's main thread: first loaded on a Dask
worker's task thread, it corrupts the heap when the worker process exits or restarts
(glibc aborts with "malloc_consolidate(): unaligned fastbin chunk detected", and a restart
can hang). A plugin's ``setup`` runs on the worker's main thread, on every worker that
joins, restarted ones included.

The same plugin compiles the bake's kernels into the worker's numba cache before its first
task (``meshtool warmup --commands bake``; docs/numerics.md, "Cold start"): where the cache
is filled already that only loads them, otherwise the tasks would each wait for the compile.
A failure there is a warning, never a dead worker.
"""

from __future__ import annotations

import contextlib
import warnings

import distributed

__all__ = ["MainThreadImports"]


class MainThreadImports(distributed.WorkerPlugin):
    """Import the libraries that must be loaded on the worker's main thread."""

    name = "meshtool-main-thread-imports"

    def setup(self, worker):
        with contextlib.suppress(ImportError):
            import pymeshlab  # noqa: F401
        try:
            from .cli.warmup import warm
            warm(("bake",))
        except Exception as exc:  # noqa: BLE001 - the tasks compile instead
            warnings.warn(f"meshtool warmup on the worker failed: {exc}", stacklevel=1)
