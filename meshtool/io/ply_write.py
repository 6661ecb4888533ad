"""Binary PLY writer (schema "meshtool/1", docs/schema.md): any elements, scalar and list
properties of any type, comments, and the bake record.

For the common case the bytes follow trimesh's ``export_ply`` exactly (one numpy structured
array per element, the same header lines; a test checks byte equality), which is the fast
path SCHEMA.md measured (0.23 s for 1.3M faces, against 6.3 s for plyfile's writer). It is
written here rather than called so that every property keeps its name and type, list
properties (a face's wedge ``texcoord``) and other elements are written back bit-exact, and no
trimesh object, hash or cache is built for a write. Elements are packed
:data:`WRITE_ROWS` records at a time, gathering their rows from the source arrays block by
block (a polygon's properties reach each of its triangles without an (F,) copy).

:func:`write_asset_ply` (:mod:`meshtool.io.asset_ply` builds its elements from an Asset) is
what the bake uses; :func:`ply_bytes` / :func:`write_ply` are the simple form (positions,
triangles, float32 normals, float face properties).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass

import numpy as np

from ..errors import BadMeshError

__all__ = ["PlyProperty", "PlyElement", "Pending", "Blockwise", "encode_ply", "write_elements", "ply_bytes",
           "write_ply", "read_ply_record", "RECORD_PREFIX", "FACE_PROPERTIES", "PLY_TYPE_NAMES"]

#: Header comment carrying the bake record (parameters, input stamp, statistics) as JSON.
RECORD_PREFIX = "comment meshtool "

#: Characters of the record per comment line (vcglib/MeshLab fail on header lines of ~1000).
RECORD_LINE = 200

#: Face properties written after ``vertex_indices``, all float32 (libigl aborts on mixed types).
FACE_PROPERTIES = ("eta", "bound", "normalize", "quality")

#: numpy dtype -> PLY type name.
PLY_TYPE_NAMES = {
    np.dtype("int8"): "char", np.dtype("uint8"): "uchar", np.dtype("int16"): "short",
    np.dtype("uint16"): "ushort", np.dtype("int32"): "int", np.dtype("uint32"): "uint",
    np.dtype("float32"): "float", np.dtype("float64"): "double",
}

#: Records per block when writing a file (bounds the packed copies: ~29 MiB of faces).
WRITE_ROWS = 1 << 20


def _ply_type(dtype) -> str:
    dt = np.dtype(dtype).newbyteorder("=")
    if dt not in PLY_TYPE_NAMES:
        raise BadMeshError(f"cannot write a PLY property of dtype {dtype}")
    return PLY_TYPE_NAMES[dt]


class Blockwise:
    """A scalar column computed a block of rows at a time from another: ``fn(source[rows])``,
    so that the writer needs no (N,) copy of it (the bake's ``quality``: eta as float32 with
    +inf as the float32 maximum). ``fn`` is elementwise. ``np.asarray`` of it is the whole
    column."""

    def __init__(self, source, fn):
        self.source = np.asarray(source)
        self.fn = fn
        self.shape = self.source.shape
        self.ndim = self.source.ndim

    def __len__(self) -> int:
        return len(self.source)

    def __getitem__(self, rows):
        return self.fn(self.source[rows])

    def __array__(self, dtype=None, copy=None):
        out = self.fn(self.source)
        return out if dtype is None else out.astype(dtype, copy=False)


def _values(p):
    """A property's values as an array, or its :class:`Blockwise` (sliced per block)."""
    return p.values if isinstance(p.values, Blockwise) else np.asarray(p.values)


@dataclass(frozen=True, eq=False)
class PlyProperty:
    """Properties of one element with one source array.

    Attributes
    ----------
    names : tuple of str
        Scalar properties: one name per column of ``values`` (``("x", "y", "z")``). A list
        property: its one name.
    values : ndarray or Blockwise
        Scalars: (N,) or (N, len(names)). A fixed-length list: (N, k). A ragged list: flat,
        with ``counts``. A :class:`Blockwise` column (scalars only) is computed per block.
    dtype : numpy dtype
        The type written (values are cast as ``astype`` casts them).
    count_dtype : numpy dtype or None
        A list property's length type (None for scalars).
    counts : (N,) int or None
        A ragged list's lengths.
    """

    names: tuple
    values: np.ndarray
    dtype: np.dtype
    count_dtype: np.dtype | None = None
    counts: np.ndarray | None = None

    @property
    def is_list(self) -> bool:
        return self.count_dtype is not None

    def header_lines(self) -> list:
        if self.is_list:
            return [f"property list {_ply_type(self.count_dtype)} {_ply_type(self.dtype)} "
                    f"{self.names[0]}\n"]
        t = _ply_type(self.dtype)
        return [f"property {t} {n}\n" for n in self.names]


@dataclass(frozen=True, eq=False)
class PlyElement:
    """One element to write.

    Attributes
    ----------
    name : str
    count : int
    properties : tuple of PlyProperty
    rows : (count,) int64 or None
        Row ``i`` of the element is row ``rows[i]`` of every property's ``values`` (None: the
        values are in element order). Applied a block at a time.
    """

    name: str
    count: int
    properties: tuple
    rows: np.ndarray | None = None

    def check(self) -> None:
        """Raise BadMeshError when a property's rows do not match the element."""
        for p in self.properties:
            v = _values(p)
            if v.ndim == 0:
                continue
            n = len(p.counts) if p.counts is not None else len(v)
            if self.rows is None and n != self.count:
                raise BadMeshError(f"{self.name} property {p.names[0]!r} must have {self.count} "
                                   f"rows, got {n}")
            if p.counts is not None and self.rows is not None:
                raise BadMeshError(f"{self.name} property {p.names[0]!r}: a ragged list with "
                                   "row selection is not supported")


@dataclass(frozen=True, eq=False)
class Pending:
    """A top-level record value that is still being computed while the body is written.

    ``placeholder`` has exactly the length the value will have (the geometry checksum's
    ``"meshtool-faces-1:F:"`` + 32 hex digits): the header is written with it, and once the
    body is written, again with ``future.result()`` at the same offset, before the file is
    synced and renamed into place.
    """

    placeholder: str
    future: object          #: concurrent.futures.Future of a str


def _settled(record, final: bool):
    """The record with each :class:`Pending` value as its placeholder or its result."""
    if record is None or not any(isinstance(v, Pending) for v in record.values()):
        return record
    out = {}
    for k, v in record.items():
        if isinstance(v, Pending):
            v = v.future.result() if final else v.placeholder
            if final and len(v) != len(record[k].placeholder):   # pragma: no cover - a bug
                raise ValueError(f"record value {k!r} is {len(v)} characters, its placeholder "
                                 f"{len(record[k].placeholder)}")
        out[k] = v
    return out


def _header(elements, comments, record) -> bytes:
    lines = ["ply\n", "format binary_little_endian 1.0\n"]
    for kw, text in comments or ():
        text = str(text).replace("\r", " ").replace("\n", " ")
        lines.append(f"{kw} {text}\n" if text else f"{kw}\n")
    if record is not None:
        text = json.dumps(record, separators=(",", ":"), sort_keys=True, allow_nan=False)
        # one JSON document cut into comment lines: MeshLab's header parser rejects long lines
        lines += [RECORD_PREFIX + text[i:i + RECORD_LINE] + "\n"
                  for i in range(0, len(text), RECORD_LINE)]
    for el in elements:
        lines.append(f"element {el.name} {el.count}\n")
        for p in el.properties:
            lines += p.header_lines()
    lines.append("end_header\n")
    return "".join(lines).encode("latin-1", "replace")


def _fields(el: PlyElement):
    """The structured dtype of an element without ragged lists (None when it has one)."""
    fields = []
    for i, p in enumerate(el.properties):
        dt = np.dtype(p.dtype).newbyteorder("<")
        if p.counts is not None:
            return None
        if p.is_list:
            k = 1 if np.asarray(p.values).ndim == 1 else int(np.shape(p.values)[1])
            fields.append((f"\0n{i}", np.dtype(p.count_dtype).newbyteorder("<")))
            fields.append((f"\0v{i}", dt, (k,)))
        elif len(p.names) == 1:
            fields.append((f"\0s{i}", dt))
        else:
            fields.append((f"\0s{i}", dt, (len(p.names),)))
    return np.dtype(fields)


def _pick(values, rows, s, e):
    return values[s:e] if rows is None else values[rows[s:e]]


def _blocks(el: PlyElement, rows_per_block: int | None):
    """The element's bytes, ``rows_per_block`` records at a time (one reused buffer), or in
    one block when None."""
    n = el.count
    dt = _fields(el)
    if dt is None:
        yield _ragged_bytes(el)
        return
    step = max(1, rows_per_block or max(n, 1))
    buf = np.empty(min(n, step) if rows_per_block else 0, dtype=dt)
    for s in range(0, n, step):
        e = min(n, s + step)
        pack = buf[: e - s] if rows_per_block else np.empty(e - s, dtype=dt)
        _pack(el, dt, s, e, pack)
        yield memoryview(pack).cast("B")


def _pack(el: PlyElement, dt, s: int, e: int, pack) -> None:
    """Records ``[s, e)`` of ``el`` into ``pack``, a structured array of ``e - s`` rows of
    :func:`_fields`'s ``dt``."""
    with np.errstate(over="ignore", invalid="ignore"):   # beyond float32: inf, as astype
        for i, p in enumerate(el.properties):
            v = _values(p)
            if p.is_list:
                k = dt.fields[f"\0v{i}"][0].shape[0] if dt.fields[f"\0v{i}"][0].shape else 1
                pack[f"\0n{i}"] = k
                _put(pack, f"\0v{i}", _pick(v, el.rows, s, e).reshape(e - s, k))
            elif v.ndim == 0:
                pack[f"\0s{i}"] = v
            else:
                _put(pack, f"\0s{i}", _pick(v, el.rows, s, e))


def _put(pack, name: str, values) -> None:
    """``pack[name] = values`` (cast as ``astype`` casts): the values cast to the field's
    type in a contiguous block first, then copied into the records as fixed-size opaque
    items. numpy's casting assignment into a strided, unaligned field is the slow part of
    packing (21M faces: 0.25 s against 0.16 s, measured in one process)."""
    ftype, offset = pack.dtype.fields[name][:2]
    base, shape = ftype.subdtype if ftype.subdtype else (ftype, ())
    rows = len(pack)
    block = np.ascontiguousarray(np.asarray(values).astype(base, copy=False)
                                 ).reshape(rows, *shape)
    item = np.dtype((np.void, ftype.itemsize))
    np.ndarray((rows,), dtype=item, buffer=pack, offset=offset,
               strides=(pack.itemsize,))[...] = block.view(item).reshape(rows)


def _ragged_bytes(el: PlyElement) -> bytes:
    """An element with a ragged list, packed by scattering each field into a byte buffer."""
    n = el.count
    sizes = np.zeros(n, dtype=np.int64)
    layout = []
    for p in el.properties:
        dt = np.dtype(p.dtype).newbyteorder("<")
        v = np.asarray(p.values)
        if p.is_list:
            cdt = np.dtype(p.count_dtype).newbyteorder("<")
            if p.counts is not None:
                counts = np.asarray(p.counts, dtype=np.int64)
                flat = v.reshape(-1)
            else:
                k = 1 if v.ndim == 1 else v.shape[1]
                counts = np.full(n, k, dtype=np.int64)
                flat = (v if el.rows is None else v[el.rows]).reshape(-1)
            layout.append(("list", cdt, dt, counts, flat, sizes.copy()))
            sizes += cdt.itemsize + counts * dt.itemsize
        else:
            vals = v if el.rows is None else v[el.rows]
            vals = vals.reshape(n, -1)
            layout.append(("scalar", None, dt, None, vals, sizes.copy()))
            sizes += dt.itemsize * vals.shape[1]
    starts = np.zeros(n, dtype=np.int64)
    np.cumsum(sizes[:-1], out=starts[1:])
    out = np.zeros(int(sizes.sum()), dtype=np.uint8)

    def put(pos, arr):
        b = np.ascontiguousarray(arr).view(np.uint8).reshape(len(pos), -1)
        out[pos[:, None] + np.arange(b.shape[1])] = b

    for kind, cdt, dt, counts, vals, off in layout:
        base = starts + off
        if kind == "scalar":
            for j in range(vals.shape[1]):
                put(base + j * dt.itemsize, vals[:, j].astype(dt))
            continue
        put(base, counts.astype(cdt))
        if len(vals):
            first = base + cdt.itemsize
            row_of = np.repeat(np.arange(n), counts)
            within = np.arange(len(vals)) - np.repeat(np.cumsum(counts) - counts, counts)
            put(first[row_of] + within * dt.itemsize, vals.astype(dt))
    return out.tobytes()


def encode_ply(elements, *, comments=(), record=None) -> list:
    """A binary little-endian PLY as a list of byte blocks (header first).

    Parameters
    ----------
    elements : sequence of PlyElement
        In file order.
    comments : sequence of (keyword, text)
        ``comment`` / ``obj_info`` header lines, written in order before the record.
    record : dict, optional
        JSON bake record, written as ``comment meshtool ...`` lines (:data:`RECORD_LINE`
        characters each, concatenated on reading).
    """
    for el in elements:
        el.check()
    return [_header(elements, comments, _settled(record, True)),
            *(bytes(b) for el in elements for b in _blocks(el, None))]


def write_elements(path, elements, *, comments=(), record=None) -> int:
    """Write :func:`encode_ply`'s file to ``path`` atomically (temporary file, fsync,
    rename), packing :data:`WRITE_ROWS` records at a time. Returns the size in bytes.

    A :class:`Pending` value of ``record`` is waited for after the body is written (the
    header is then rewritten in place with it), so that computing it overlaps the write."""
    from .atomic import DirectWriter, atomic_path, preallocate
    for el in elements:
        el.check()
    size = 0
    with atomic_path(path) as tmp:
        head = _header(elements, comments, _settled(record, False))
        body = [_fields(el) for el in elements]
        total = None if None in body else \
            len(head) + sum(el.count * dt.itemsize for el, dt in zip(elements, body))
        w = DirectWriter.open(tmp) if total is not None and total >= DIRECT_BYTES else None
        if w is not None:
            try:
                preallocate(w.fd, total)
                size = _write_direct(w, elements, body, head)
                final = _settled(record, True)
                if final is not record:      # Pending values: the header again, same length
                    _rewrite_header(w.fd, elements, comments, final, head)
            finally:
                w.close()
            return size
        with open(tmp, "wb") as fh:
            reserved = total is not None and preallocate(fh, total)
            fh.write(head)
            size += len(head)
            for el in elements:
                for block in _blocks(el, WRITE_ROWS):
                    fh.write(block)
                    size += len(block)
            if reserved:
                fh.truncate(size)            # the reservation was the size written (tested)
            final = _settled(record, True)
            if final is not record:          # Pending values: the header again, same length
                fh.flush()
                _rewrite_header(fh.fileno(), elements, comments, final, head)
    return size


#: From this many bytes (fixed-size records only) a PLY is written with ``O_DIRECT``
#: (:class:`meshtool.io.atomic.DirectWriter`): at 21M faces (861 MB) the bake's write
#: stage took 0.70 s so against 1.99 s buffered (medians of 5, in one process).
DIRECT_BYTES = 32 << 20


def _write_direct(w, elements, body, head) -> int:
    """The file through a :class:`~meshtool.io.atomic.DirectWriter`: each block of records
    packed straight into its staging buffer. Returns the size."""
    w.write(head)
    for el, dt in zip(elements, body):
        step = max(1, min(WRITE_ROWS, w.capacity // max(1, dt.itemsize)))
        for s in range(0, el.count, step):
            e = min(el.count, s + step)
            n = (e - s) * dt.itemsize
            _pack(el, dt, s, e, np.frombuffer(w.reserve(n), dtype=dt, count=e - s))
            w.commit(n)
    return w.finish()


def _rewrite_header(fd: int, elements, comments, record, head: bytes) -> None:
    again = _header(elements, comments, record)
    if len(again) != len(head):      # pragma: no cover - guarded by _settled
        raise ValueError("the PLY header changed length")
    os.pwrite(fd, again, 0)


def _simple_elements(vertices, faces, vertex_normals, face_properties, vertex_properties):
    vertices, faces = np.asarray(vertices), np.asarray(faces)
    n_v, n_f = len(vertices), len(faces)
    vprops = [PlyProperty(("x", "y", "z"), vertices, np.dtype("<f4")),
              PlyProperty(("nx", "ny", "nz"), vertex_normals, np.dtype("<f4"))]
    for name, arr in (vertex_properties or {}).items():
        a = np.asarray(arr)
        if a.shape != (n_v,):
            raise BadMeshError(f"vertex property {name!r} must have shape ({n_v},), got {a.shape}")
        vprops.append(PlyProperty((name,), a, a.dtype))
    if n_f and faces.max(initial=0) > np.iinfo(np.int32).max:  # pragma: no cover
        raise BadMeshError("vertex index does not fit PLY int")
    fprops = [PlyProperty(("vertex_indices",), faces, np.dtype("<i4"), np.dtype("u1"))]
    for name, arr in face_properties.items():
        a = np.asarray(arr)
        if a.shape != (n_f,):
            raise BadMeshError(f"face property {name!r} must have shape ({n_f},), got {a.shape}")
        fprops.append(PlyProperty((name,), a, np.dtype("<f4")))
    return [PlyElement("vertex", n_v, tuple(vprops)), PlyElement("face", n_f, tuple(fprops))]


def ply_bytes(vertices, faces, vertex_normals, *, face_properties: dict,
              vertex_properties: dict | None = None, record: dict | None = None) -> list:
    """Encode a baked triangle mesh as binary little-endian PLY (the simple form).

    Parameters
    ----------
    vertices : (V, 3) float
        Written as float32 ``x y z``.
    faces : (F, 3) int
        Written as ``property list uchar int vertex_indices``.
    vertex_normals : (V, 3) float32
        Written as ``nx ny nz``: the normals the flags were computed from.
    face_properties : dict[str, (F,) array]
        Extra face properties in order (e.g. ``eta bound normalize quality``), cast to float32.
    vertex_properties : dict[str, (V,) array], optional
        Extra scalar vertex properties in order, written in their own dtype.
    record : dict, optional
        JSON-serialisable bake record (``comment meshtool ...`` header lines).

    Returns
    -------
    list of bytes
        Header and element blocks (write them in order; ``b"".join`` for one buffer).
    """
    return encode_ply(_simple_elements(vertices, faces, vertex_normals, face_properties,
                                       vertex_properties), record=record)


def write_ply(path, vertices, faces, vertex_normals, *, face_properties: dict,
              vertex_properties: dict | None = None, record: dict | None = None) -> int:
    """Write :func:`ply_bytes` to ``path`` atomically (temporary file, fsync, rename), packing
    :data:`WRITE_ROWS` records at a time. Returns the size in bytes."""
    return write_elements(path, _simple_elements(vertices, faces, vertex_normals,
                                                 face_properties, vertex_properties),
                          record=record)


def read_ply_record(path) -> dict | None:
    """The bake record in a PLY header written by meshtool, or None (not ours / unreadable)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(1 << 20)
    except OSError:
        return None
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        return None
    return record_of_comments(head[:end].decode("latin-1").split("\n"))


def record_of_comments(lines) -> dict | None:
    """The meshtool record in PLY header lines (``comment meshtool ...``), or None."""
    parts = [line[len(RECORD_PREFIX):].rstrip("\r") for line in lines
             if line.startswith(RECORD_PREFIX)]
    if not parts:
        return None
    try:
        rec = json.loads("".join(parts))
    except ValueError:
        return None
    return rec if isinstance(rec, dict) else None

