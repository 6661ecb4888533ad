"""One place that configures numba for meshtool's compiled kernels (import before using them).

numba tries the TBB threading layer first and warns when the installed TBB is too old; meshtool
prefers OpenMP, then numba's own workqueue, so no such warning reaches a user. The layer is
chosen at the first parallel launch, so this only has to run before that.

The thread count the kernels may use is kept here too (:func:`set_num_threads`,
:func:`get_num_threads`, per Python thread as numba keeps its own): the criteria kernels are
serial and split a large input over a thread pool of that many threads
(:mod:`meshtool.kernels.criteria_fast`), the ``parallel=True`` kernels read numba's setting,
which is set to the same number.
"""

import contextlib
import threading

import numba

numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]

_local = threading.local()


def max_threads() -> int:
    """The most threads any kernel may use: ``NUMBA_NUM_THREADS`` (default: the CPU count)."""
    return int(numba.config.NUMBA_NUM_THREADS)


def get_num_threads() -> int:
    """Threads the kernels may use in this Python thread (default :func:`max_threads`); unlike
    ``numba.get_num_threads`` this does not start numba's threading layer."""
    return getattr(_local, "n", max_threads())


def set_num_threads(n: int) -> int:
    """Let the kernels use at most ``n`` threads (in this thread); returns the previous count.
    The threading layer is chosen above, before numba launches it."""
    before = get_num_threads()
    _local.n = max(1, min(int(n), max_threads()))
    numba.set_num_threads(_local.n)
    return before


@contextlib.contextmanager
def num_threads(n: int):
    """:func:`set_num_threads` for the duration of the block (a batch task: 1, the workers
    are the parallelism; ``--jobs N`` in one process: N)."""
    before = set_num_threads(n)
    try:
        yield
    finally:
        set_num_threads(before)
