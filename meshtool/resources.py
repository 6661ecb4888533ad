"""Memory budget: refuse a mesh too big for memory before it is read, instead of swapping.

The bake of a mesh holds its faces, corner normals, criteria and flags at once, plus what the
reader and writer need on the way. :data:`BYTES_PER_FACE` and :data:`BYTES_PER_VERTEX` are the
peak resident memory per face and per vertex measured by ``scripts/bench_memory.py`` (see
docs/robustness.md), rounded up. :func:`check_memory` compares the estimate with a budget
(default: the memory the system reports as available) and raises :class:`ResourceError`;
:func:`declared_counts` reads the face and vertex counts a file declares from its header only,
so that :func:`check_file_memory` decides before anything big is allocated.

Examples
--------
>>> estimate_bytes(1_000_000, 500_000) - estimate_bytes(0, 0) == 500_000_000
True
>>> check_memory(10, 10, "tiny.ply", budget_bytes=10**9) > 0
True
"""

from __future__ import annotations

import os
import re
import struct

from .errors import MeshtoolError, ResourceError

#: BLAS thread pools: meshtool only calls BLAS on (N, 3) arrays, and OpenBLAS's idle threads
#: spin after each such call (one np.dot per bake cost ~1 s of CPU over a 20-file batch and
#: took the second core from the other --jobs 2 worker). OpenBLAS / MKL read these when numpy
#: is first imported: the CLI sets them at start, a parallel batch for its fork server.
BLAS_SINGLE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

__all__ = ["BYTES_PER_FACE", "BYTES_PER_VERTEX", "FIXED_BYTES", "estimate_bytes",
           "available_memory_bytes", "check_memory", "declared_counts", "check_file_memory"]

#: Peak RSS per face of a whole bake (load, normals, criteria, flags, PLY write), rounded up;
#: measured by scripts/bench_memory.py, recorded in docs/robustness.md.
BYTES_PER_FACE = 400
#: Peak RSS per vertex (positions, normals, the writer's copies), rounded up.
BYTES_PER_VERTEX = 200
#: The interpreter and the libraries a bake imports (measured: 164 MiB on 2 faces), rounded up.
FIXED_BYTES = 200 * 2**20


def estimate_bytes(n_faces: int, n_vertices: int) -> int:
    """Estimated peak memory of baking a mesh, in bytes:
    ``F * BYTES_PER_FACE + V * BYTES_PER_VERTEX + FIXED_BYTES``."""
    return int(n_faces) * BYTES_PER_FACE + int(n_vertices) * BYTES_PER_VERTEX + FIXED_BYTES


def available_memory_bytes() -> int | None:
    """Memory available to a new allocation without swapping, in bytes (None if unknown).

    ``MemAvailable`` of /proc/meminfo (Linux), else ``SC_AVPHYS_PAGES * SC_PAGE_SIZE``; the
    smaller of that and a cgroup v2 ``memory.max`` limit minus current usage, when one is set.
    """
    avail = None
    try:
        with open("/proc/meminfo", "rb") as fh:
            for line in fh:
                if line.startswith(b"MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except OSError:
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            avail = None
    try:
        with open("/sys/fs/cgroup/memory.max") as fh:
            limit = fh.read().strip()
        if limit != "max":
            with open("/sys/fs/cgroup/memory.current") as fh:
                used = int(fh.read().strip())
            room = max(int(limit) - used, 0)
            avail = room if avail is None else min(avail, room)
    except (OSError, ValueError):
        pass
    return avail


def _gib(n: int) -> str:
    return f"{n / 2**30:.2f} GiB"


def check_memory(n_faces: int, n_vertices: int, path=None, *, budget_bytes: int | None = None) -> int:
    """Raise :class:`ResourceError` when baking a mesh of this size would not fit in memory.

    Parameters
    ----------
    n_faces, n_vertices : int
        Triangle and vertex counts (declared by the file or known).
    path : str or PathLike, optional
        Named in the error message.
    budget_bytes : int, optional
        The budget; default: :func:`available_memory_bytes` (no check when that is unknown).

    Returns
    -------
    int
        The estimate in bytes (:func:`estimate_bytes`).

    Raises
    ------
    ResourceError
        ``"PATH: mesh of F faces and V vertices needs about X GiB ..., more than the budget of Y GiB"``.
    """
    need = estimate_bytes(n_faces, n_vertices)
    budget = available_memory_bytes() if budget_bytes is None else int(budget_bytes)
    if budget is not None and need > budget:
        what = "memory budget" if budget_bytes is not None else "available memory"
        raise ResourceError(
            f"mesh of {int(n_faces):,} faces and {int(n_vertices):,} vertices needs about "
            f"{_gib(need)} ({BYTES_PER_FACE} bytes per face, {BYTES_PER_VERTEX} per vertex, "
            f"{FIXED_BYTES // 2**20} MiB fixed), "
            f"more than the {what} of {_gib(budget)}; not processed", path)
    return need


# ----------------------------------------------------------------------------- header peeks

_HEAD = 1 << 16


def _ply_counts(head: bytes):
    end = head.find(b"end_header")
    if end < 0:
        return None
    counts = dict((m.group(1), int(m.group(2))) for m in
                  re.finditer(rb"^\s*element\s+(\S+)\s+(\d+)", head[:end], re.M))
    if b"face" not in counts and b"vertex" not in counts:
        return None
    return counts.get(b"face", 0), counts.get(b"vertex", 0)


def _off_counts(head: bytes):
    lines = [ln.split(b"#")[0].strip() for ln in head.split(b"\n")[:64]]
    lines = [ln for ln in lines if ln]
    if not lines or not lines[0].upper().lstrip(b"CNST4").startswith(b"OFF"):
        return None
    first = lines[0].split()
    if len(first) >= 2 and first[1].upper() == b"BINARY":
        return None                       # binary OFF: counts follow as int32, read below
    nums = first[1:] if len(first) > 1 else (lines[1].split() if len(lines) > 1 else [])
    try:
        v, f = int(nums[0]), int(nums[1])
    except (IndexError, ValueError):
        return None
    return f, v


def _gltf_counts(doc: dict):
    """(faces, vertices) over the default scene's mesh instances (the glTF layer's traversal);
    None if the node graph is not a tree."""
    acc = doc.get("accessors") or []

    def count(i):
        try:
            return int(acc[i].get("count", 0))
        except (IndexError, TypeError, AttributeError, ValueError):
            return 0

    from .gltf import mesh_instances     # numpy: kept off the CLI's start (BLAS settings)

    mesh_cost = []
    for m in doc.get("meshes") or []:
        f = v = 0
        for p in (m or {}).get("primitives") or [] if isinstance(m, dict) else []:
            if not isinstance(p, dict):
                continue
            mode = p.get("mode", 4)
            nv = count((p.get("attributes") or {}).get("POSITION", -1))
            ni = count(p["indices"]) if "indices" in p else nv
            v += nv
            f += ni // 3 if mode == 4 else max(ni - 2, 0) if mode in (5, 6) else 0
        mesh_cost.append((f, v))
    try:
        instances = mesh_instances(doc)
    except MeshtoolError:            # a cycle or two parents (invalid glTF): the reader says so
        return None
    total_f = sum(mesh_cost[i.mesh][0] for i in instances if i.mesh < len(mesh_cost))
    total_v = sum(mesh_cost[i.mesh][1] for i in instances if i.mesh < len(mesh_cost))
    return total_f, total_v


def _count_records(fh, patterns, lower=False):
    """Occurrences of each pattern in a file, read in 16 MiB chunks (patterns may span chunks)."""
    counts = [0] * len(patterns)
    keep = max(len(p) for p in patterns) - 1
    prev = b"\n"
    while True:
        chunk = fh.read(1 << 24)
        if not chunk:
            break
        if lower:
            chunk = chunk.lower()
        buf = prev + chunk
        for k, p in enumerate(patterns):
            # a match lying entirely inside ``prev`` was counted with the previous chunk
            counts[k] += buf.count(p) - prev.count(p)
        prev = buf[-keep:] if keep else b""
    return counts


def declared_counts(path) -> tuple[int, int] | None:
    """The (faces, vertices) a file declares, read from its header only; None when unknown.

    PLY: the ``element`` lines; binary STL: the triangle count; OFF: the count line; GLB and
    glTF: accessor counts over the default scene's node instances; OBJ: ``f`` and ``v``
    records counted in one pass over the bytes (polygons count as one face each).
    Never raises for a corrupt file (that is the reader's job): returns None instead.
    """
    p = str(path)
    ext = os.path.splitext(p)[1].lower()
    try:
        size = os.path.getsize(p)
        with open(p, "rb") as fh:
            head = fh.read(_HEAD)
            if ext == ".ply":
                return _ply_counts(head)
            if ext == ".off":
                c = _off_counts(head)
                if c is None and b"BINARY" in head[:64].upper():
                    i = head.upper().index(b"BINARY") + len(b"BINARY")
                    i = head.index(b"\n", i) + 1
                    nv, nf = struct.unpack_from("<ii", head, i)
                    c = (nf, nv)
                return c
            if ext == ".stl":
                if size >= 84:
                    n = struct.unpack_from("<I", head, 80)[0]
                    if 84 + 50 * n == size:
                        return n, 3 * n
                fh.seek(0)
                nf = _count_records(fh, (b"endfacet",), lower=True)[0]
                return nf, 3 * nf
            if ext in (".glb", ".gltf"):
                from .gltf import read_json
                return _gltf_counts(read_json(p))
            if ext == ".obj":
                fh.seek(0)
                nf, nv = _count_records(fh, (b"\nf ", b"\nv "))
                return nf, nv
    except (OSError, ValueError, KeyError, IndexError, TypeError, AttributeError, struct.error,
            RecursionError, MeshtoolError):
        return None
    return None


def check_file_memory(path, *, budget_bytes: int | None = None) -> int | None:
    """:func:`check_memory` on the counts a file declares (:func:`declared_counts`).

    Call before reading a file. Returns the estimate in bytes, or None when the file's counts
    cannot be read from its header (the reader then reports what is wrong).

    Raises
    ------
    ResourceError
        The declared mesh does not fit the budget.
    """
    counts = declared_counts(path)
    if counts is None:
        return None
    return check_memory(counts[0], counts[1], path, budget_bytes=budget_bytes)
