"""One place that configures numba for meshtool's parallel kernels (import before using them).

numba tries the TBB threading layer first and warns when the installed TBB is too old; meshtool
prefers OpenMP, then numba's own workqueue, so no such warning reaches a user. The layer is
chosen at the first parallel launch, so this only has to run before that.
"""

import contextlib

import numba

numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]


def set_num_threads(n: int) -> int:
    """Let the parallel kernels use at most ``n`` threads (in this thread); returns the
    previous count. The threading layer is chosen above, before numba launches it."""
    before = numba.get_num_threads()
    numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))
    return before


@contextlib.contextmanager
def num_threads(n: int):
    """:func:`set_num_threads` for the duration of the block (a batch task: 1, the workers
    are the parallelism; ``--jobs N`` in one process: N)."""
    before = set_num_threads(n)
    try:
        yield
    finally:
        numba.set_num_threads(before)
