"""Filling large new arrays on the kernel threads: :func:`fill_rows`, :func:`cast`.

On the VMs this project measures on, the first touch of new memory is what a large bake waits
for most: casting 63M int32 to a new int64 array took 0.035-0.98 s on one thread (six runs),
0.026-0.034 s split over two. numpy releases the GIL in its copy, cast and arithmetic loops, so
the rows of a new array can be filled from several threads. The thread count is the compiled
kernels' (:func:`meshtool.kernels.jit.get_num_threads`, which ``--jobs`` sets) where that
module is loaded, else one: this module imports no numba, so a reader stays light.
"""

from __future__ import annotations

import sys

import numpy as np

__all__ = ["fill_rows", "cast", "PARALLEL_ROWS"]

#: Below this many rows (or for one thread) the work runs on the calling thread.
PARALLEL_ROWS = 1 << 20


def _threads() -> int:
    jit = sys.modules.get("meshtool.kernels.jit")
    return jit.get_num_threads() if jit is not None else 1


def fill_rows(work, n: int) -> None:
    """``work(lo, hi)`` over contiguous row ranges covering [0, n), one per kernel thread
    (on the kernel thread pool), or ``work(0, n)`` here below :data:`PARALLEL_ROWS` rows.
    ``work`` writes rows [lo, hi) of its outputs only (numpy calls that release the GIL)."""
    threads = _threads() if n >= PARALLEL_ROWS else 1
    if threads <= 1:
        if n:
            work(0, n)
        return
    from . import jit
    jit.run_ranges(work, n, threads)


def cast(src, dtype, *, copy: bool = True) -> np.ndarray:
    """``src.astype(dtype)`` (C order, a new array), its rows filled by :func:`fill_rows`;
    with ``copy=False``, ``src`` itself where it is a C-ordered array of that dtype."""
    src = np.asarray(src)
    if not copy and src.dtype == dtype and src.flags.c_contiguous:
        return src
    out = np.empty(src.shape, dtype=dtype)
    if src.ndim == 0:
        out[...] = src
        return out

    def work(lo, hi):
        np.copyto(out[lo:hi], src[lo:hi], casting="unsafe")

    fill_rows(work, len(src))
    return out
