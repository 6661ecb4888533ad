"""The worker plugin meshtool registers on a Dask cluster (imported only with a Dask client).

pymeshlab (Qt inside) must be loaded on a process's main thread: first loaded on a Dask
worker's task thread, it corrupts the heap when the worker process exits or restarts
(glibc aborts with "malloc_consolidate(): unaligned fastbin chunk detected", and a restart
can hang). A plugin's ``setup`` runs on the worker's main thread, on every worker that
joins, restarted ones included.
"""

from __future__ import annotations

import contextlib

import distributed

__all__ = ["MainThreadImports"]


class MainThreadImports(distributed.WorkerPlugin):
    """Import the libraries that must be loaded on the worker's main thread."""

    name = "meshtool-main-thread-imports"

    def setup(self, worker):
        with contextlib.suppress(ImportError):
            import pymeshlab  # noqa: F401
