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
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["atomic_path", "atomic_write_bytes", "preallocate", "DirectWriter", "TEMP_SUFFIX",
           "remove_stale_temps", "process_running"]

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
        w = DirectWriter.open(tmp) if len(data) >= DIRECT_BYTES else None
        if w is not None:
            try:
                preallocate(w.fd, len(data))
                w.write(data)
                w.finish()
            finally:
                w.close()
            return
        with open(tmp, "wb") as fh:
            preallocate(fh, len(data))
            fh.write(data)


#: Files at least this large are written with ``O_DIRECT`` (:class:`DirectWriter`).
DIRECT_BYTES = 32 << 20


#: Files at least this large are preallocated (:func:`preallocate`).
PREALLOCATE_BYTES = 8 << 20

_FALLOCATE = None


def preallocate(fh, size: int) -> bool:
    """Reserve the blocks of a file about to be written from its start: ``size`` bytes.

    Linux's ``fallocate(2)`` (mode 0: the file is ``size`` bytes of zeros until written; never
    glibc's emulation, which writes the zeros). On ext4, writing 861 MB into a preallocated
    file took 0.09-0.10 s in six runs, into a plain new one 0.15-2.0 s (median 1.2 s: the
    delayed allocation of each page while the kernel reclaims memory). Files under
    :data:`PREALLOCATE_BYTES`, other systems, and file systems without it: nothing is done.

    Parameters
    ----------
    fh : binary file object opened for writing, empty, or its descriptor
    size : int
        The bytes that will be written. A caller that writes fewer truncates the file.

    Returns
    -------
    bool
        Whether the blocks were reserved.
    """
    global _FALLOCATE
    if size < PREALLOCATE_BYTES or not sys.platform.startswith("linux"):
        return False
    if _FALLOCATE is None:
        try:
            import ctypes
            libc = ctypes.CDLL(None, use_errno=True)
            fn = libc.fallocate
            fn.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int64, ctypes.c_int64]
            fn.restype = ctypes.c_int
            _FALLOCATE = fn
        except (OSError, AttributeError):  # pragma: no cover - no such libc function
            _FALLOCATE = False
    if not _FALLOCATE:  # pragma: no cover
        return False
    if not isinstance(fh, int):
        fh.flush()
        fh = fh.fileno()
    return _FALLOCATE(fh, 0, 0, int(size)) == 0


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


class DirectWriter:
    """Sequential writes of a large new file that bypass the page cache (``O_DIRECT``).

    Every output is fsynced before it is renamed into place (:func:`atomic_path`), so its
    bytes go to the disk before the bake ends anyway; writing them directly saves copying
    them into the page cache first, and the pages that copy needs. On this project's VMs
    861 MB took 0.18-0.21 s so (and ~0 s to fsync) against 0.17-1.8 s buffered (and 0.1 s
    to fsync): a buffered write waits for every new page the kernel must find.

    Data is staged in two page-aligned buffers of ``capacity`` bytes each: while one is
    written (on a background thread; ``os.write`` releases the GIL), the caller fills the
    other, so the writes overlap the packing of the next records. Writes go out in file
    order, one at a time, in multiples of :data:`ALIGN` bytes; :meth:`finish` writes the
    unaligned tail without ``O_DIRECT``. Where ``O_DIRECT`` is refused (a file system
    without it, another OS), :meth:`open` returns None and the caller writes as usual; a
    write refused later goes on buffered. A write's error is raised by the next call.

    Use: ``view = w.reserve(n)`` (a writable memoryview of ``n`` bytes), fill it,
    ``w.commit(n)``; or ``w.write(data)``; then ``size = w.finish()``; always ``close()``.
    """

    #: File offsets, lengths and buffer addresses of direct writes are multiples of this.
    ALIGN = 4096

    def __init__(self, fd: int, capacity: int):
        import mmap
        self.fd = fd
        self.capacity = max(self.ALIGN, capacity // self.ALIGN * self.ALIGN)
        self._bufs = [mmap.mmap(-1, self.capacity + self.ALIGN) for _ in range(2)]
        self._views = [memoryview(b) for b in self._bufs]
        self._active = 0                # the buffer being filled
        self._view = self._views[0]
        self._pending = 0               # staged bytes not yet written
        self.size = 0                   # bytes handed in
        self._pool = None               # the background writer (one thread, made lazily)
        self._inflight = None           # the Future of the write under way

    @classmethod
    def open(cls, path, capacity: int = 16 << 20):
        """A writer on a new (truncated) ``path``, or None where ``O_DIRECT`` is refused."""
        flag = getattr(os, "O_DIRECT", 0)
        if not flag:  # pragma: no cover - not Linux
            return None
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | flag, 0o600)
        except OSError:
            return None
        return cls(fd, capacity)

    def reserve(self, n: int) -> memoryview:
        """``n`` (at most ``capacity``) writable staging bytes after those staged."""
        if n > self.capacity:
            raise ValueError(f"reserve({n}) exceeds the staging capacity {self.capacity}")
        if self._pending + n > len(self._view):
            self._flush()
        return self._view[self._pending:self._pending + n]

    def commit(self, n: int) -> None:
        """The first ``n`` bytes of the last :meth:`reserve` are data."""
        self._pending += n
        self.size += n
        if self._pending >= self.capacity:
            self._flush()

    def write(self, data) -> None:
        """Stage a copy of ``data`` (any size)."""
        data = memoryview(data).cast("B")
        while len(data):
            k = min(len(data), self.capacity)
            self.reserve(k)[:] = data[:k]
            self.commit(k)
            data = data[k:]

    def _flush(self) -> None:
        """Hand the aligned part of the staged bytes to the background writer (after the
        write before it is done) and stage the rest at the front of the other buffer."""
        n = self._pending // self.ALIGN * self.ALIGN
        self._wait()
        full = self._view
        self._active = 1 - self._active
        self._view = self._views[self._active]
        rest = self._pending - n
        self._view[:rest] = full[n:self._pending]
        self._pending = rest
        if n:
            if self._pool is None:
                from concurrent.futures import ThreadPoolExecutor
                self._pool = ThreadPoolExecutor(1, thread_name_prefix="meshtool-write")
            self._inflight = self._pool.submit(self._write_all, full[:n])

    def _write_all(self, view) -> None:
        """Write ``view`` at the file's offset (the background writer's task)."""
        done = 0
        while done < len(view):
            try:
                done += os.write(self.fd, view[done:])
            except OSError as exc:
                if exc.errno != 22 or not self._buffered():   # EINVAL: no direct I/O here
                    raise
        view.release()

    def _wait(self) -> None:
        """Wait for the write under way; raise its error."""
        if self._inflight is not None:
            f, self._inflight = self._inflight, None
            f.result()

    def _buffered(self) -> bool:
        """Turn ``O_DIRECT`` off for this file; whether it was on."""
        import fcntl
        flags = fcntl.fcntl(self.fd, fcntl.F_GETFL)
        if not flags & os.O_DIRECT:
            return False
        fcntl.fcntl(self.fd, fcntl.F_SETFL, flags & ~os.O_DIRECT)
        return True

    def finish(self) -> int:
        """Write what is staged (the tail buffered) and return the file's size."""
        self._flush()
        self._wait()
        self._buffered()
        view = self._view[:self._pending]
        while len(view):
            view = view[os.write(self.fd, view):]
        self._pending = 0
        return self.size

    def close(self) -> None:
        """Wait for the write under way (its error is not raised here: the caller is
        finishing or already unwinding), close the file, free the buffers."""
        try:
            self._wait()
        except OSError:
            pass
        if self._pool is not None:
            self._pool.shutdown(wait=True)
        os.close(self.fd)
        for view, buf in zip(self._views, self._bufs):
            try:
                view.release()
                buf.close()
            except BufferError:     # a view of the staging buffer is still alive (an error
                pass                # while packing into it): the buffer goes with that view
