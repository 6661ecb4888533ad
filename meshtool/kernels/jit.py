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
import os
import threading
from concurrent.futures import Future, ThreadPoolExecutor

import numba
from numba.core import sigutils
from numba.core.compiler_lock import global_compiler_lock

numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]


def _import_arraymath_without_scipy() -> None:
    """Import ``numba.np.arraymath`` (numba's first compile or cache load does) with its
    import-time BLAS probe answered by whether scipy is installed, not by importing
    ``scipy.linalg`` (0.14 s of every command's start, for ``np.dot`` in compiled code, which
    meshtool's kernels do not use). numba's own ``ensure_blas`` is left as it is: a kernel
    that does use ``np.dot`` imports scipy when it is compiled, as before."""
    import importlib.util
    try:
        from numba.np import linalg
        original = linalg.ensure_blas
    except (ImportError, AttributeError):  # pragma: no cover - another numba
        return

    def probe():
        if importlib.util.find_spec("scipy") is None:
            raise ImportError("scipy 0.16+ is required for linear algebra")

    linalg.ensure_blas = probe
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        linalg.ensure_blas = original


_import_arraymath_without_scipy()

_local = threading.local()

#: Below this many faces, a kernel that is not compiled yet (neither in memory nor in numba's
#: disk cache) is replaced by its numpy stand-in, bit for bit the same numbers
#: (:func:`call`): at 20k faces the stand-ins take milliseconds, compiling the kernels 1 to 20 s
#: each (docs/numerics.md, cold start). 400,000 keeps the second refined level of a 20k-face
#: ``lod`` (327,680 faces) on the stand-ins, where each pass takes well under a second. 0:
#: always compile (``meshtool warmup``; the test suite sets the environment variable
#: ``MESHTOOL_COLD_FACES=0``, so that the compiled kernels are what it tests).
COLD_FACES = int(os.environ.get("MESHTOOL_COLD_FACES", 400_000))


def start_contexts() -> None:
    """Build numba's CPU typing and target contexts now (their registries: ~0.07 s), as the
    first kernel call or cache load would (:mod:`meshtool.kernels.prestart` calls this on a
    background thread while a mesh is read). Compiles nothing."""
    from numba.core.registry import cpu_target
    # built first, outside the compiler lock: numba builds them under their own lock and
    # takes the compiler lock inside (CPUContext.init); taking the two the other way round
    # deadlocked against a kernel defined on the main thread meanwhile
    typing_context = cpu_target.typing_context
    target_context = cpu_target.target_context
    with global_compiler_lock:
        typing_context.refresh()
        target_context.refresh()


def is_ready(dispatcher, *args) -> bool:
    """Whether ``dispatcher(*args)`` runs without compiling: the specialization for these
    argument types is in memory, or in numba's disk cache (then it is loaded here, as the call
    would load it, in milliseconds). Never compiles.

    The check uses numba's dispatcher internals (``overloads``, ``_cache.load_overload``, as
    ``Dispatcher.compile`` does); where they are missing it answers True (the call compiles,
    as before).
    """
    try:
        sig = tuple(dispatcher.typeof_pyval(a) for a in args)
        if sig in dispatcher.overloads:
            return True
        with global_compiler_lock:
            if sig in dispatcher.overloads:
                return True
            cres = dispatcher._cache.load_overload(sigutils.normalize_signature(sig)[0],
                                                   dispatcher.targetctx)
            if cres is None:
                return False
            dispatcher.targetctx.insert_user_function(cres.entry_point, cres.fndesc,
                                                      [cres.library])
            dispatcher.add_overload(cres)
        return True
    except AttributeError:  # pragma: no cover - another numba's internals
        return True


def cold(n: int, dispatcher, *args) -> bool:
    """Whether a kernel call over ``n`` faces should take the numpy stand-in: ``n`` is below
    :data:`COLD_FACES` and ``dispatcher(*args)`` would compile (:func:`is_ready`)."""
    return 0 < n < COLD_FACES and not is_ready(dispatcher, *args)


def call(n: int, dispatcher, stand_in, *args):
    """``dispatcher(*args)``, or ``stand_in(*args)`` (same results bit for bit, tested per
    kernel) where :func:`cold` says so."""
    if cold(n, dispatcher, *args):
        return stand_in(*args)
    return dispatcher(*args)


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


# ----------------------------------------------------------------------------- threads

_POOL = None
_POOL_PID = None
_POOL_LOCK = threading.Lock()


def pool() -> ThreadPoolExecutor:
    """The process's kernel thread pool (made again after a fork: threads do not survive it)."""
    global _POOL, _POOL_PID
    with _POOL_LOCK:
        if _POOL is None or _POOL_PID != os.getpid():
            _POOL = ThreadPoolExecutor(max_workers=max(1, max_threads()),
                                       thread_name_prefix="meshtool-kernel")
            _POOL_PID = os.getpid()
        return _POOL


#: Below this many items :func:`run_ranges` runs on the calling thread: a thread pool costs
#: more than it gains (a glTF file of 123 primitives of ~8,500 faces baked 1.4x faster on one
#: thread).
SERIAL_ITEMS = 1 << 16


def ranges(n: int, parts: int):
    """``parts`` contiguous (lo, hi) ranges covering [0, n), sizes differing by at most 1."""
    step, extra = divmod(n, max(1, parts))
    out, lo = [], 0
    for k in range(max(1, parts)):
        hi = lo + step + (k < extra)
        if hi > lo:
            out.append((lo, hi))
        lo = hi
    return out


def run_ranges(work, n: int, threads: int | None = None) -> list:
    """``[work(lo, hi) for each range]`` over [0, n): one range per thread the kernels may use
    (:func:`get_num_threads`) on :func:`pool`, or the whole of it on the calling thread below
    :data:`SERIAL_ITEMS`; ``threads`` (the caller's own threshold decided it) overrides that.
    ``work`` calls a ``nogil`` kernel on its slice; the results come back in range order, so a
    caller that combines them in that order gets the same answer for any thread count where
    the combination is exact (per-item outputs; integer sums)."""
    if threads is None:
        threads = get_num_threads() if n >= SERIAL_ITEMS else 1
    parts = ranges(n, threads)
    if len(parts) <= 1:
        return [work(lo, hi) for lo, hi in parts]
    return [fut.result() for fut in [pool().submit(work, lo, hi) for lo, hi in parts]]


def overlapped(fn, *args, threads: int | None = None) -> Future:
    """``fn(*args)`` on a thread of its own while the caller goes on (a write), as a Future.

    Only where this thread's kernels may use two threads or more; the new thread's kernels
    get ``threads`` (default: one fewer, so that the caller keeps a core; all of them for a
    caller that mostly waits, as an ``O_DIRECT`` write does). Otherwise ``fn`` runs here,
    now, and the Future is already done (``--jobs 1`` stays one core).
    """
    fut: Future = Future()
    n = get_num_threads()

    def run():
        if n > 1:
            _local.n = max(1, min(n, n - 1 if threads is None else int(threads)))
        try:
            fut.set_result(fn(*args))
        except BaseException as exc:  # noqa: BLE001 - handed to whoever waits for it
            fut.set_exception(exc)

    if n > 1:
        threading.Thread(target=run, name="meshtool-overlapped", daemon=True).start()
    else:
        run()
    return fut
