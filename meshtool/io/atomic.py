"""Atomic file writes: a temporary file in the destination folder, fsync, then ``os.replace``.

A reader (or a rerun after ``kill -9``) sees either the old file, no file, or the complete new
file, never a partial one. Temporary names start with ``.`` and end with ``.meshtool-tmp`` so a
crashed run's leftovers are recognisable (:func:`remove_stale_temps`).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

__all__ = ["atomic_path", "atomic_write_bytes", "TEMP_SUFFIX", "remove_stale_temps"]

#: Suffix of every temporary file meshtool writes.
TEMP_SUFFIX = ".meshtool-tmp"


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. Windows
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path, *, fsync: bool = True):
    """Yield a temporary path next to ``path``; on success it is fsynced and renamed to ``path``.

    On any exception the temporary file is removed and ``path`` is left untouched.

    Examples
    --------
    >>> import os, tempfile
    >>> d = tempfile.mkdtemp()
    >>> with atomic_path(os.path.join(d, "a.txt")) as tmp:
    ...     _ = open(tmp, "w").write("hello")
    >>> open(os.path.join(d, "a.txt")).read()
    'hello'
    """
    path = Path(path)
    folder = path.parent
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=TEMP_SUFFIX, dir=folder)
    os.close(fd)
    try:
        yield Path(tmp)
        if fsync:
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
        if fsync:
            _fsync_dir(folder)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path, data: bytes, *, fsync: bool = True) -> None:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename)."""
    with atomic_path(path, fsync=fsync) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, owned by someone else
        return True
    return True


def remove_stale_temps(folder) -> int:
    """Remove temporary files under ``folder`` left by a killed meshtool run.

    A temporary file's name carries the id of the process writing it
    (``.NAME.PID.XXXX.meshtool-tmp``); only files whose process is gone are removed, so a
    second run writing into the same folder at the same time is not disturbed.

    Returns
    -------
    int
        How many were removed.
    """
    n = 0
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    for p in folder.rglob("*" + TEMP_SUFFIX):
        parts = p.name.split(".")
        pid = next((int(x) for x in reversed(parts[:-2]) if x.isdigit()), None)
        if not p.name.startswith(".") or pid is None or (pid != os.getpid() and _pid_alive(pid)):
            continue
        if pid == os.getpid():
            continue
        with contextlib.suppress(OSError):
            p.unlink()
            n += 1
    return n
