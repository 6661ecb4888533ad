"""numba's import and its compiler contexts, started on a background thread while the first
input is read (:func:`prestart`).

A bake, lod, report or render process spends about 0.25 s importing numba and building its
typing and target contexts before its first kernel runs, and none of that needs the mesh. The
PLY reader's work (mapping the file, gathering and casting its records, checking indices) is
numpy, which releases the GIL, so on a second core the two overlap. Nothing here compiles or
loads a kernel; importing this module imports nothing heavy.
"""

from __future__ import annotations

import sys
import threading

__all__ = ["prestart"]

_thread: threading.Thread | None = None


def prestart() -> bool:
    """Start importing numba (through :mod:`meshtool.kernels.jit`) and refreshing its CPU
    typing and target contexts on a daemon thread, once per process (``meshtool bake`` calls
    it first thing; :func:`meshtool.bake.bake_file` too). Returns whether it
    started one (not where numba is imported already).

    A module the caller then imports waits for the background import (Python's per-module
    import locks), so the result is the same as without it; an error there is left for the
    caller's own import to raise.
    """
    global _thread
    if _thread is not None or "numba" in sys.modules:
        return False

    def run() -> None:
        try:
            from . import jit
            jit.start_contexts()
        except Exception:  # noqa: BLE001 - the caller's own import raises it, with context
            pass

    _thread = threading.Thread(target=run, name="meshtool-prestart", daemon=True)
    _thread.start()
    import atexit
    atexit.register(wait)       # a process that ends first (a bad input) does not end mid-import
    return True


def wait() -> None:
    """Wait for the background start (at exit; tests)."""
    if _thread is not None:
        _thread.join()
