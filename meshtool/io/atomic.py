"""Atomic file writes: a temporary file in the destination folder, fsync, then ``os.replace``.

A reader (or a rerun after ``kill -9``) sees either the old file, no file, or the complete new
file, never a partial one. Temporary names start with ``.`` and end with ``.meshtool-tmp`` so a
crashed run's leftovers are recognisable (:func:`remove_stale_temps`).
"""

from __future__ import annotations

import contextlib
import os
import re
import socket
import tempfile
import time
from pathlib import Path

__all__ = ["atomic_path", "atomic_write_bytes", "TEMP_SUFFIX", "remove_stale_temps",
           "process_running"]

#: Suffix of every temporary file meshtool writes.
TEMP_SUFFIX = ".meshtool-tmp"

#: A temporary file written from another host (a shared file system, a cluster's workers) is
#: only removed once it is this old: its writer's process cannot be asked from here.
FOREIGN_TEMP_AGE_S = 3600.0


def _host_tag() -> str:
    """This host's name as it appears in temporary file names (no dots)."""
    return re.sub(r"[^A-Za-z0-9_-]", "_", socket.gethostname())[:64] or "host"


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
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{_host_tag()}~{os.getpid()}.",
                               suffix=TEMP_SUFFIX, dir=folder)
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


def _proc_stat(pid: int):
    """(state, start time in seconds since the epoch) of ``pid`` from Linux ``/proc``, or None
    where ``/proc`` does not answer (another system, or the process is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        boot = next(float(line.split()[1]) for line in Path("/proc/stat").read_text().splitlines()
                    if line.startswith("btime "))
        return fields[0], boot + int(fields[19]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, StopIteration):
        return None


def _running_since(pid: int):
    """False when ``pid`` has exited (gone, or a zombie nobody has reaped yet), else its start
    time in seconds since the epoch (None where ``/proc`` does not tell)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, owned by someone else
        pass
    stat = _proc_stat(pid)
    if stat is None:
        return None
    return False if stat[0] in ("Z", "X") else stat[1]


def process_running(pid: int) -> bool:
    """Whether process ``pid`` exists and has not exited.

    A zombie (exited, not yet reaped) has exited: a killed worker whose parent died too stays
    one where nothing reaps orphans (PID 1 of a container is often a shell).
    """
    return _running_since(pid) is not False


def _writer_alive(pid: int, mtime: float) -> bool:
    """Whether process ``pid`` may still be writing a temporary file last modified at ``mtime``:
    it is running and started before that (else its id was reused, the writer is gone)."""
    started = _running_since(pid)
    # 5 s of slack: the boot time in /proc/stat is whole seconds, and the wall clock may be
    # stepped; a reused pid that slips through only leaves a temporary file for a later run
    return started is None or (started is not False and started <= mtime + 5.0)


def remove_stale_temps(folder, *, own: bool = False) -> int:
    """Remove temporary files under ``folder`` left by a killed meshtool run.

    A temporary file's name carries the host and id of the process writing it
    (``.NAME.HOST~PID.XXXX.meshtool-tmp``); only files whose process is gone (exited, a
    zombie, or its id since reused by a newer process) are removed, so a second run writing
    into the same folder at the same time is not disturbed. A file from another host (a
    shared file system) is removed once it is :data:`FOREIGN_TEMP_AGE_S` old.

    ``own=True`` also removes this process's own temporary files: for a process that writes
    one file at a time and is unwinding (Ctrl-C may land after ``mkstemp`` made the file and
    before :func:`atomic_path` could take charge of it).

    Returns
    -------
    int
        How many were removed.
    """
    n = 0
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    here = _host_tag()
    for p in folder.rglob("*" + TEMP_SUFFIX):
        parts = p.name.split(".")
        host, _, pid_text = (parts[-3] if len(parts) >= 4 else "").rpartition("~")
        if pid_text.isdigit():
            pid = int(pid_text)
        else:   # names written before the host was part of them: .NAME.PID.XXXX.meshtool-tmp
            host, pid = "", next((int(x) for x in reversed(parts[:-2]) if x.isdigit()), None)
        mine = pid == os.getpid() and host in ("", here)
        if not p.name.startswith(".") or pid is None or (mine and not own):
            continue
        with contextlib.suppress(OSError):
            mtime = p.stat().st_mtime
            if mine or (time.time() - mtime > FOREIGN_TEMP_AGE_S if host not in ("", here)
                        else not _writer_alive(pid, mtime)):
                p.unlink()
                n += 1
    return n
