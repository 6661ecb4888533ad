"""glTF accessors: one table of component types for reading and writing (as trimesh's
``exchange/gltf.py`` keeps one ``_dtypes`` table), decoding (byteStride, sparse, normalized
integers, KHR_mesh_quantization), primitive triangles, and the writer's binary buffer.

Every function takes a :class:`~meshtool.gltf.document.Document` (or its ``json`` dict and
buffers through it) and raises :class:`~meshtool.errors.BadFileError` naming the file for any
malformed field: nothing else escapes.
"""

from __future__ import annotations

import numpy as np

from ..errors import BadFileError, MeshtoolError

__all__ = ["COMPONENT_DTYPES", "TYPE_COMPONENTS", "NORMALIZED_DIVISORS", "TRIANGLE_MODES",
           "MODE_NAMES", "ARRAY_BUFFER", "ELEMENT_ARRAY_BUFFER", "component_type",
           "read_accessor", "accessor_count", "primitive_triangles", "decode_normalized",
           "BufferBuilder", "finite_bounds", "FLT_MAX"]

#: glTF componentType -> numpy dtype (little-endian), for reading and writing.
COMPONENT_DTYPES = {5120: np.dtype("<i1"), 5121: np.dtype("<u1"), 5122: np.dtype("<i2"),
                    5123: np.dtype("<u2"), 5125: np.dtype("<u4"), 5126: np.dtype("<f4")}
#: accessor type -> number of components.
TYPE_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9,
                   "MAT4": 16}
_TYPE_OF = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}
#: Divisors of the glTF normalized-integer formulas (``f = max(c / d, -1)`` for signed types).
NORMALIZED_DIVISORS = {np.dtype("<i1"): 127.0, np.dtype("<u1"): 255.0,
                       np.dtype("<i2"): 32767.0, np.dtype("<u2"): 65535.0,
                       np.dtype("<u4"): 4294967295.0}
#: Primitive modes read as faces: TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN.
TRIANGLE_MODES = (4, 5, 6)
MODE_NAMES = {0: "POINTS", 1: "LINES", 2: "LINE_LOOP", 3: "LINE_STRIP", 4: "TRIANGLES",
              5: "TRIANGLE_STRIP", 6: "TRIANGLE_FAN"}
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
#: Largest count of an accessor without bufferView (all zeros but sparse entries): a cap so a
#: tiny corrupt file cannot ask for gigabytes.
MAX_ZERO_ACCESSOR = 1 << 26
#: The largest float32: what +inf (an undefined criterion) is stored as in accessor data.
FLT_MAX = float(np.finfo(np.float32).max)


def component_type(dtype) -> int:
    """The glTF componentType of a numpy dtype (the inverse of :data:`COMPONENT_DTYPES`)."""
    dt = np.dtype(dtype).newbyteorder("<")
    for k, v in COMPONENT_DTYPES.items():
        if v == dt:
            return k
    raise ValueError(f"no glTF component type for {dtype}")


def _get(items, index, what, path):
    if not isinstance(items, list):
        items = []
    if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(items):
        raise BadFileError(f"{what} {index!r} does not exist (the file has {len(items)})", path)
    item = items[index]
    if not isinstance(item, dict):
        raise BadFileError(f"{what} {index} is not an object", path)
    return item


def _nonneg_int(x, what, path, default=None):
    if x is None and default is not None:
        return default
    if not isinstance(x, int) or isinstance(x, bool) or x < 0:
        raise BadFileError(f"{what} must be a non-negative integer, got {x!r}", path)
    return x


def _strided(doc, view_index, byte_offset, count, ncomp, dt, what, allow_stride,
             check_only=False):
    """(count, ncomp) array of ``dt`` read from a bufferView (bounds checked); a copy."""
    path = doc.path
    bv = _get(doc.json.get("bufferViews"), view_index, "bufferView", path)
    buf = doc.buffer(_nonneg_int(bv.get("buffer"), f"bufferView {view_index} buffer", path))
    bv_off = _nonneg_int(bv.get("byteOffset"), f"bufferView {view_index} byteOffset", path, 0)
    bv_len = _nonneg_int(bv.get("byteLength"), f"bufferView {view_index} byteLength", path)
    if bv_off + bv_len > len(buf):
        raise BadFileError(f"bufferView {view_index} (bytes {bv_off}..{bv_off + bv_len}) runs "
                           f"past the end of buffer {bv.get('buffer')} ({len(buf)} bytes)", path)
    elem = dt.itemsize * ncomp
    stride = bv.get("byteStride") if allow_stride and bv.get("byteStride") else elem
    stride = _nonneg_int(stride, f"bufferView {view_index} byteStride", path)
    if stride < elem:
        raise BadFileError(f"bufferView {view_index} byteStride {stride} is smaller than the "
                           f"{elem}-byte elements of {what}", path)
    start = bv_off + byte_offset
    end = start + (stride * (count - 1) + elem if count else 0)
    if end > bv_off + bv_len:
        raise BadFileError(f"{what} needs bytes {start}..{end} but bufferView {view_index} "
                           f"ends at {bv_off + bv_len}", path)
    if check_only:
        return None
    if count == 0:
        return np.zeros((0, ncomp), dtype=dt)
    arr = np.ndarray((count, ncomp), dtype=dt, buffer=buf, offset=start,
                     strides=(stride, dt.itemsize))
    return np.array(arr)


def accessor_count(doc, index: int) -> int:
    """The ``count`` of accessor ``index`` (validated)."""
    acc = _get(doc.json.get("accessors"), index, "accessor", doc.path)
    return _nonneg_int(acc.get("count"), f"accessor {index} count", doc.path)


def read_accessor(doc, index: int, *, raw: bool = False, check_only: bool = False):
    """Decode one accessor.

    Parameters
    ----------
    doc : Document
    index : int
    raw : bool
        True: the stored values in the accessor's component type (sparse substitution
        applied). False: float64 for FLOAT and for ``normalized`` integers (glTF formulas:
        ``max(c / 127, -1)`` int8, ``c / 255`` uint8, ``max(c / 32767, -1)`` int16,
        ``c / 65535`` uint16), int64 for other integers.
    check_only : bool
        Only check that the data is there (returns None).

    Returns
    -------
    (count, ncomp) ndarray
        ncomp is 1 (SCALAR) to 16 (MAT4).

    Raises
    ------
    BadFileError
        Bad indices, sizes or types, or data past the end of a bufferView or buffer.
    """
    try:
        return _read(doc, index, raw, check_only)
    except MeshtoolError:
        raise
    except Exception as err:   # malformed fields of unexpected types
        raise BadFileError(f"accessor {index} cannot be decoded ({type(err).__name__}: {err})",
                           doc.path) from err


def _read(doc, index, raw, check_only):
    path = doc.path
    acc = _get(doc.json.get("accessors"), index, "accessor", path)
    what = f"accessor {index}"
    dt = COMPONENT_DTYPES.get(acc.get("componentType"))
    ncomp = TYPE_COMPONENTS.get(acc.get("type"))
    if dt is None or ncomp is None:
        raise BadFileError(f"{what} has an invalid componentType {acc.get('componentType')!r} "
                           f"or type {acc.get('type')!r}", path)
    if acc.get("type") in ("MAT2", "MAT3") and dt.itemsize < 4:
        raise BadFileError(f"{what}: matrices of 1- or 2-byte components (column padding) "
                           "are not supported", path)
    count = _nonneg_int(acc.get("count"), f"{what} count", path)
    offset = _nonneg_int(acc.get("byteOffset"), f"{what} byteOffset", path, 0)
    if acc.get("bufferView") is None:
        if count > MAX_ZERO_ACCESSOR:
            raise BadFileError(f"{what} has no bufferView and a count of {count} (more than "
                               f"{MAX_ZERO_ACCESSOR}); refusing to allocate it", path)
        if check_only:
            return None
        out = np.zeros((count, ncomp), dtype=dt)
    else:
        out = _strided(doc, acc["bufferView"], offset, count, ncomp, dt, what, True, check_only)
        if check_only:
            return None
    sp = acc.get("sparse")
    if sp is not None:
        if not isinstance(sp, dict) or not isinstance(sp.get("indices"), dict) \
                or not isinstance(sp.get("values"), dict):
            raise BadFileError(f"{what} has an invalid sparse object", path)
        n = _nonneg_int(sp.get("count"), f"{what} sparse count", path)
        if n > count:
            raise BadFileError(f"{what} sparse count {n} exceeds its count {count}", path)
        si, sv = sp["indices"], sp["values"]
        idt = COMPONENT_DTYPES.get(si.get("componentType"))
        if idt is None or idt.kind != "u":
            raise BadFileError(f"{what} sparse indices have componentType "
                               f"{si.get('componentType')!r}", path)
        idx = _strided(doc, si.get("bufferView"),
                       _nonneg_int(si.get("byteOffset"), f"{what} sparse byteOffset", path, 0),
                       n, 1, idt, f"{what} sparse indices", False).reshape(-1)
        vals = _strided(doc, sv.get("bufferView"),
                        _nonneg_int(sv.get("byteOffset"), f"{what} sparse byteOffset", path, 0),
                        n, ncomp, dt, f"{what} sparse values", False)
        if n and int(idx.max()) >= count:
            raise BadFileError(f"{what} sparse index {int(idx.max())} is outside [0, {count})",
                               path)
        out[idx.astype(np.int64)] = vals
    if raw:
        return out
    if dt.kind == "f":
        return out.astype(np.float64)
    if acc.get("normalized"):
        return decode_normalized(out)
    return out.astype(np.int64)


def decode_normalized(values: np.ndarray) -> np.ndarray:
    """float64 of normalized integers by the glTF formulas (signed: ``max(c / d, -1)``)."""
    dt = values.dtype.newbyteorder("<")
    f = values.astype(np.float64) / NORMALIZED_DIVISORS[dt]
    if dt.kind == "i":
        np.maximum(f, -1.0, out=f)
    return f


def primitive_triangles(doc, prim: dict) -> np.ndarray:
    """Triangle-list indices of a primitive: (T, 3) int64 into its vertex arrays.

    TRIANGLES: consecutive triples; strips: triangle i is ``(v_i, v_{i+1+i%2}, v_{i+2-i%2})``;
    fans: ``(v_{i+1}, v_{i+2}, v_0)`` (glTF 2.0 spec, 3.7.2.1); non-indexed primitives use
    ``0 .. count-1``. (0, 3) for points and lines.

    Raises
    ------
    BadFileError
        No POSITION, a TRIANGLES index count that is not a multiple of 3, a bad index
        accessor or an index outside the vertex count.
    """
    path = doc.path
    mode = prim.get("mode", 4)
    if mode not in TRIANGLE_MODES:
        return np.zeros((0, 3), dtype=np.int64)
    attrs = prim.get("attributes") if isinstance(prim.get("attributes"), dict) else {}
    pos = attrs.get("POSITION")
    if pos is None:
        raise BadFileError("a triangle primitive has no POSITION attribute", path)
    n_vert = accessor_count(doc, pos)
    if prim.get("indices") is None:
        read_accessor(doc, pos, check_only=True)   # the count is backed by data
        idx = np.arange(n_vert, dtype=np.int64)
    else:
        ia = prim["indices"]
        a = _get(doc.json.get("accessors"), ia, "accessor", path)
        dt = COMPONENT_DTYPES.get(a.get("componentType"))
        if a.get("type") != "SCALAR" or dt is None or dt.kind != "u" or a.get("normalized"):
            raise BadFileError(f"index accessor {ia} is not an unsigned integer SCALAR", path)
        idx = read_accessor(doc, ia).reshape(-1)
        if len(idx) and int(idx.max()) >= n_vert:
            bad = int(np.count_nonzero(idx >= n_vert))
            raise BadFileError(f"{bad} indices of accessor {ia} are outside the primitive's "
                               f"{n_vert} vertices (max {int(idx.max())})", path)
    n = len(idx)
    if mode == 4:
        if n % 3:
            raise BadFileError(f"a TRIANGLES primitive has {n} indices, not a multiple of 3", path)
        return idx.reshape(-1, 3).copy()
    if n < 3:
        return np.zeros((0, 3), dtype=np.int64)
    i = np.arange(n - 2)
    if mode == 5:
        odd = i % 2
        return np.stack([idx[i], idx[i + 1 + odd], idx[i + 2 - odd]], axis=1)
    return np.stack([idx[i + 1], idx[i + 2], np.full(n - 2, idx[0])], axis=1)


def finite_bounds(values: np.ndarray):
    """Per-component (min, max) lists for an accessor's ``min``/``max``.

    JSON holds no infinities or NaN (meshtool writes ``allow_nan=False``): non-finite values
    are left out of the bounds (a component with none finite gets 0). The data keeps them;
    the validator then reports the accessor's values, as it does for the input.
    """
    a = values.reshape(len(values), -1)
    if not len(a):
        return [0] * a.shape[1], [0] * a.shape[1]
    if a.dtype.kind == "f":
        a64 = a.astype(np.float64)
        ok = np.isfinite(a64)
        lo = np.where(ok, a64, np.inf).min(axis=0)
        hi = np.where(ok, a64, -np.inf).max(axis=0)
        lo = np.where(np.isfinite(lo), lo, 0.0)
        hi = np.where(np.isfinite(hi), hi, 0.0)
        return [float(x) for x in lo], [float(x) for x in hi]
    return [int(x) for x in a.min(axis=0)], [int(x) for x in a.max(axis=0)]


class BufferBuilder:
    """The writer's one binary buffer: appended byte ranges become bufferViews and accessors.

    Parameters
    ----------
    doc : dict
        The output JSON; ``bufferViews`` and ``accessors`` are appended to (created if absent).

    Attributes
    ----------
    size : int
        Bytes appended so far.
    """

    def __init__(self, doc: dict):
        self.doc = doc
        self.chunks: list = []
        self.size = 0
        doc.setdefault("accessors", [])
        doc.setdefault("bufferViews", [])

    def append(self, data) -> int:
        """Append bytes (4-byte aligned); their offset."""
        pad = -self.size % 4
        if pad:
            self.chunks.append(b"\0" * pad)
            self.size += pad
        off = self.size
        self.chunks.append(data)
        self.size += len(data)
        return off

    def view(self, data, target=None, stride=None) -> int:
        """A new bufferView of ``data`` in buffer 0; its index."""
        off = self.append(data)
        bv = {"buffer": 0, "byteLength": len(data)}
        if off:
            bv["byteOffset"] = off
        if stride:
            bv["byteStride"] = stride
        if target:
            bv["target"] = target
        self.doc["bufferViews"].append(bv)
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, arr, type_: str | None = None, *, target=None, normalized=False,
                 minmax=False) -> int:
        """A new accessor holding ``arr`` (N, k) in its own dtype; its index.

        Vertex attributes (``target=ARRAY_BUFFER``) get elements padded to 4 bytes (a
        byteStride), as the specification requires. Floats are written as float32.
        ``minmax`` writes ``min``/``max`` over the finite values (:func:`finite_bounds`).
        """
        arr = np.asarray(arr)
        arr = arr.reshape(arr.shape[0], -1) if arr.ndim != 2 else arr
        if arr.dtype.kind == "f" and arr.dtype != np.float32:
            with np.errstate(over="ignore"):
                arr = arr.astype(np.float32)
        ct = component_type(arr.dtype)
        if type_ is None:
            type_ = _TYPE_OF[arr.shape[1]]
        le = np.ascontiguousarray(arr, dtype=arr.dtype.newbyteorder("<"))
        row = le.dtype.itemsize * le.shape[1]
        stride = None
        if target == ARRAY_BUFFER and row % 4:
            stride = row + (-row % 4)
            padded = np.zeros((le.shape[0], stride), dtype=np.uint8)
            padded[:, :row] = le.view(np.uint8).reshape(le.shape[0], row)
            data = padded.tobytes()
        else:
            data = le.tobytes()
        acc = {"bufferView": self.view(data, target, stride), "componentType": ct,
               "count": int(arr.shape[0]), "type": type_}
        if normalized:
            acc["normalized"] = True
        if minmax:
            acc["min"], acc["max"] = finite_bounds(le)
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def indices(self, tris, n_vertices: int) -> int:
        """An index accessor of triangles (uint16 when ``n_vertices <= 65535``: 65535 itself
        is the primitive restart value, else uint32)."""
        flat = np.ascontiguousarray(tris, dtype=np.int64).reshape(-1, 1)
        dt = np.uint16 if n_vertices <= 65535 else np.uint32
        return self.accessor(flat.astype(dt), "SCALAR", target=ELEMENT_ARRAY_BUFFER)

    def blob(self) -> bytes:
        """The buffer's bytes (padded to 4)."""
        return b"".join(bytes(c) if not isinstance(c, bytes) else c for c in self.chunks) + \
            b"\0" * (-self.size % 4)
