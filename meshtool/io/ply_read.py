"""PLY reader (ascii, binary_little_endian, binary_big_endian) with numpy.

Why not trimesh's reader: it puts the triangles of a mixed triangle/quad file before the
quads (``trimesh.geometry.triangulate_quads``), which breaks face order, and its binary reader
rejects lists of varying length (mixed polygons). plyfile rejects headers with stray text lines
(ply/assimp/Wuson.ply). This reader:

* parses the header leniently (stray lines are skipped with a warning; ``float32``/``uint8``
  style type names are accepted; trailing spaces ignored);
* reads binary elements with one ``np.frombuffer`` of a structured dtype when every list of
  an element has the same length as in its first row (the usual all-triangle case), else
  walks the rows (mixed polygons);
* reads ascii bodies as one token stream (the same fixed-length fast path);
* checks the header's counts against the data (truncated data is an error, extra data a
  warning).
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field

import numpy as np

from ..errors import BadFileError
from .base import RawMesh, parse_numbers, read_bytes
from .polygons import triangulate_polygons

__all__ = ["read_ply"]

_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_NORMAL_NAMES = (("nx", "ny", "nz"), ("normal_x", "normal_y", "normal_z"))


@dataclass
class _Prop:
    name: str
    dtype: str                     # numpy type code without byte order, e.g. "f4"
    count_dtype: str | None = None  # list length type for list properties


@dataclass
class _Element:
    name: str
    count: int
    props: list = field(default_factory=list)

    @property
    def has_list(self) -> bool:
        return any(p.count_dtype for p in self.props)


def _parse_header(data: bytes, path, warnings):
    m = re.search(rb"(?:^|\n)end_header[ \t]*(\r?\n|$)", data[:1 << 20])
    if m is None:
        raise BadFileError("PLY header has no end_header line (truncated or not a PLY file)", path)
    header = data[:m.start() + 1].decode("latin-1").splitlines()
    body_start = m.end()
    if not header or header[0].strip() != "ply":
        raise BadFileError("not a PLY file (first line is not 'ply')", path)
    fmt = None
    elements: list[_Element] = []
    for lineno, raw in enumerate(header[1:], start=2):
        tok = raw.split()
        if not tok or tok[0] in ("comment", "obj_info"):
            continue
        if tok[0] == "format":
            if len(tok) < 2 or tok[1] not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise BadFileError(f"PLY header line {lineno}: unknown format {raw.strip()!r}", path)
            fmt = tok[1]
        elif tok[0] == "element":
            if len(tok) != 3 or not tok[2].isdigit():
                raise BadFileError(f"PLY header line {lineno}: bad element line {raw.strip()!r}",
                                   path)
            elements.append(_Element(tok[1], int(tok[2])))
        elif tok[0] == "property":
            if not elements:
                raise BadFileError(f"PLY header line {lineno}: property before any element", path)
            try:
                if tok[1] == "list":
                    _, _, ct, it, name = tok
                    prop = _Prop(name, _TYPES[it], _TYPES[ct])
                    if prop.count_dtype[0] == "f":
                        raise KeyError(ct)
                else:
                    _, t, name = tok
                    prop = _Prop(name, _TYPES[t])
            except (ValueError, KeyError, IndexError):
                raise BadFileError(f"PLY header line {lineno}: bad property {raw.strip()!r}",
                                   path) from None
            if any(p.name == prop.name for p in elements[-1].props):
                raise BadFileError(f"PLY header line {lineno}: duplicate property "
                                   f"{prop.name!r} in element {elements[-1].name!r}", path)
            elements[-1].props.append(prop)
        else:
            warnings.append(f"PLY header line {lineno} ignored (not a PLY keyword): "
                            f"{raw.strip()[:60]!r}")
    if fmt is None:
        raise BadFileError("PLY header has no format line", path)
    return fmt, elements, body_start


# ----------------------------------------------------------------------------- binary
def _read_binary(data: bytes, offset: int, elements, endian: str, path, warnings):
    out = {}
    for el in elements:
        if not el.has_list:
            dt = np.dtype([(p.name, endian + p.dtype) for p in el.props])
            need = el.count * dt.itemsize
            if offset + need > len(data):
                raise _truncated(el, path, (len(data) - offset) // max(dt.itemsize, 1))
            arr = np.frombuffer(data, dt, el.count, offset)
            out[el.name] = {p.name: arr[p.name] for p in el.props}
            offset += need
            continue
        got = _binary_fixed_lists(data, offset, el, endian)
        if got is None:
            got = _binary_one_list(data, offset, el, endian, path)
        if got is None:
            got = _binary_walk(data, offset, el, endian, path)
        out[el.name], offset = got
    if offset < len(data):
        warnings.append(f"{len(data) - offset} bytes after the last PLY element ignored")
    return out


def _binary_fixed_lists(data, offset, el, endian):
    """Whole element with one frombuffer when each list has its first row's length, else None."""
    if el.count == 0:
        return {p.name: (np.zeros(0, np.int64), np.zeros(0, p.dtype)) if p.count_dtype
                else np.zeros(0, p.dtype) for p in el.props}, offset
    fields = []
    pos = offset
    for p in el.props:
        if p.count_dtype:
            cdt = np.dtype(endian + p.count_dtype)
            if pos + cdt.itemsize > len(data):
                return None
            k = int(np.frombuffer(data, cdt, 1, pos)[0])
            fields.append(("\0n" + p.name, cdt))
            if k:
                fields.append((p.name, np.dtype(endian + p.dtype), (k,)))
            pos += cdt.itemsize + k * np.dtype(p.dtype).itemsize
        else:
            fields.append((p.name, np.dtype(endian + p.dtype)))
            pos += np.dtype(p.dtype).itemsize
    dt = np.dtype(fields)
    if offset + el.count * dt.itemsize > len(data):
        return None
    arr = np.frombuffer(data, dt, el.count, offset)
    res = {}
    for p in el.props:
        if p.count_dtype:
            n = arr["\0n" + p.name]
            k = int(n[0])
            if not bool(np.all(n == k)):
                return None
            # (count, k) view into the file's bytes (no copy: the reader converts it once);
            # every row has k entries, the counts are a broadcast view
            vals = arr[p.name] if k else np.zeros(0, p.dtype)
            res[p.name] = (np.broadcast_to(np.int64(k), (el.count,)), vals)
        else:
            res[p.name] = arr[p.name]
    return res, offset + el.count * dt.itemsize


def _binary_one_list(data, offset, el, endian, path):
    """Rows with one list of varying length (mixed polygons): a light loop finds each row's
    start from its list length, then every field is gathered with numpy. None when the
    element has more than one list."""
    lists = [i for i, p in enumerate(el.props) if p.count_dtype]
    if len(lists) != 1:
        return None
    li = lists[0]
    lp = el.props[li]
    pre = sum(np.dtype(p.dtype).itemsize for p in el.props[:li])
    post = sum(np.dtype(p.dtype).itemsize for p in el.props[li + 1:])
    csize = np.dtype(lp.count_dtype).itemsize
    isize = np.dtype(lp.dtype).itemsize
    signed = lp.count_dtype[0] == "i"
    order = "little" if endian == "<" else "big"
    n_data = len(data)
    counts = np.empty(el.count, dtype=np.int64)
    starts = np.empty(el.count, dtype=np.int64)
    off = offset
    fixed = pre + csize + post
    view = memoryview(data)
    for row in range(el.count):
        at = off + pre
        if at + csize > n_data:
            raise _truncated(el, path, row)
        k = view[at] if csize == 1 and not signed else \
            int.from_bytes(view[at:at + csize], order, signed=signed)
        if k < 0:
            raise BadFileError(f"PLY element {el.name!r} row {row}: negative list length {k}", path)
        counts[row] = k
        starts[row] = off
        off += fixed + k * isize
    if off > n_data:
        raise _truncated(el, path, el.count - 1)
    raw = np.frombuffer(data, np.uint8)
    res = {}
    col = 0
    for i, p in enumerate(el.props):
        if i == li:
            first = starts + pre + csize
            n_val = int(counts.sum())
            row_of = np.repeat(np.arange(el.count), counts)
            within = np.arange(n_val) - np.repeat(np.cumsum(counts) - counts, counts)
            pos = first[row_of] + within * isize
            vals = raw[pos[:, None] + np.arange(isize)].reshape(-1).view(endian + p.dtype)
            res[p.name] = (counts, vals.astype(p.dtype))
            continue
        size = np.dtype(p.dtype).itemsize
        rel = col if i < li else None
        if rel is None:                       # after the list: from the row's end
            base = starts + pre + csize + counts * isize + (col - pre)
        else:
            base = starts + rel
        vals = raw[base[:, None] + np.arange(size)].reshape(-1).view(endian + p.dtype)
        res[p.name] = vals.astype(p.dtype)
        col += size
    return res, off


def _binary_walk(data, offset, el, endian, path):
    """Row by row (lists of varying length, e.g. mixed triangles and quads)."""
    scal = {p.name: [] for p in el.props if not p.count_dtype}
    lists = {p.name: ([], []) for p in el.props if p.count_dtype}
    n_data = len(data)
    for row in range(el.count):
        for p in el.props:
            if p.count_dtype:
                cfmt = endian + _struct_code(p.count_dtype)
                cs = struct.calcsize(cfmt)
                if offset + cs > n_data:
                    raise _truncated(el, path, row)
                (k,) = struct.unpack_from(cfmt, data, offset)
                offset += cs
                vfmt = f"{endian}{k}{_struct_code(p.dtype)}"
                vs = struct.calcsize(vfmt)
                if k < 0 or offset + vs > n_data:
                    raise _truncated(el, path, row)
                lists[p.name][0].append(k)
                lists[p.name][1].extend(struct.unpack_from(vfmt, data, offset))
                offset += vs
            else:
                fmt = endian + _struct_code(p.dtype)
                s = struct.calcsize(fmt)
                if offset + s > n_data:
                    raise _truncated(el, path, row)
                scal[p.name].append(struct.unpack_from(fmt, data, offset)[0])
                offset += s
    res = {}
    for p in el.props:
        if p.count_dtype:
            c, v = lists[p.name]
            res[p.name] = (np.asarray(c, dtype=np.int64), np.asarray(v, dtype=p.dtype))
        else:
            res[p.name] = np.asarray(scal[p.name], dtype=p.dtype)
    return res, offset


def _struct_code(t: str) -> str:
    return {"i1": "b", "u1": "B", "i2": "h", "u2": "H", "i4": "i", "u4": "I",
            "f4": "f", "f8": "d"}[t]


def _truncated(el, path, got_rows):
    return BadFileError(f"PLY data truncated: header declares {el.count} {el.name!r} rows, "
                        f"the data ends after row {max(int(got_rows), 0)}", path)


# ----------------------------------------------------------------------------- ascii
def _read_ascii(data: bytes, offset: int, elements, path, warnings):
    body = data[offset:]
    try:
        vals = parse_numbers(body)
    except ValueError:
        bad = next((t for t in body.split() if not _is_number(t)), b"?")
        raise BadFileError(f"PLY ascii data: not a number: {bad[:40]!r}", path) from None
    pos = 0
    out = {}
    for el in elements:
        if not el.has_list or el.count == 0:
            nprop = len(el.props)
            need = el.count * nprop
            if pos + need > len(vals):
                raise _truncated(el, path, (len(vals) - pos) // max(nprop, 1))
            table = vals[pos:pos + need].reshape(el.count, nprop)
            res = {}
            for j, p in enumerate(el.props):
                if p.count_dtype:
                    res[p.name] = (np.zeros(0, np.int64), np.zeros(0, p.dtype))
                else:
                    res[p.name] = _cast(table[:, j], p, el, path)
            out[el.name] = res
            pos += need
            continue
        got = _ascii_fixed_lists(vals, pos, el, path)
        if got is None:
            got = _ascii_walk(vals, pos, el, path)
        out[el.name], pos = got
    if pos < len(vals):
        warnings.append(f"{len(vals) - pos} values after the last PLY element ignored")
    return out


def _is_number(t: bytes) -> bool:
    try:
        float(t)
        return True
    except ValueError:
        return False


def _cast(values: np.ndarray, p: _Prop, el, path) -> np.ndarray:
    """float64 text values to the property's type (integers must be whole numbers)."""
    if p.dtype[0] == "f":
        return values.astype(p.dtype)
    if not bool(np.all(values % 1 == 0)):
        raise BadFileError(f"PLY element {el.name!r} property {p.name!r} is an integer type but "
                           "holds a non-integer value", path)
    return values.astype(np.int64).astype(p.dtype)


def _list_len(x: float, el, path) -> int:
    if not (x >= 0 and x % 1 == 0):
        raise BadFileError(f"PLY element {el.name!r}: bad list length {x!r}", path)
    return int(x)


def _ascii_fixed_lists(vals, pos, el, path):
    layout = []   # (prop, column, k)
    col = 0
    for p in el.props:
        if p.count_dtype:
            if pos + col >= len(vals):
                return None
            k = _list_len(vals[pos + col], el, path)
            layout.append((p, col, k))
            col += 1 + k
        else:
            layout.append((p, col, None))
            col += 1
    need = el.count * col
    if pos + need > len(vals):
        return None
    table = vals[pos:pos + need].reshape(el.count, col)
    res = {}
    for p, c, k in layout:
        if k is None:
            res[p.name] = _cast(table[:, c], p, el, path)
        else:
            if not bool(np.all(table[:, c] == k)):
                return None
            res[p.name] = (np.full(el.count, k, dtype=np.int64),
                           _cast(table[:, c + 1:c + 1 + k].reshape(-1), p, el, path))
    return res, pos + need


def _ascii_walk(vals, pos, el, path):
    """Row by row (lists of varying length)."""
    n_val = len(vals)
    scal = {p.name: [] for p in el.props if not p.count_dtype}
    lists = {p.name: ([], []) for p in el.props if p.count_dtype}
    for row in range(el.count):
        for p in el.props:
            if pos >= n_val:
                raise _truncated(el, path, row)
            if p.count_dtype:
                k = _list_len(vals[pos], el, path)
                if pos + 1 + k > n_val:
                    raise _truncated(el, path, row)
                lists[p.name][0].append(k)
                lists[p.name][1].append(vals[pos + 1:pos + 1 + k])
                pos += 1 + k
            else:
                scal[p.name].append(vals[pos])
                pos += 1
    res = {}
    for p in el.props:
        if p.count_dtype:
            c, v = lists[p.name]
            flat = np.concatenate(v) if v else np.zeros(0)
            res[p.name] = (np.asarray(c, dtype=np.int64), _cast(flat, p, el, path))
        else:
            res[p.name] = _cast(np.asarray(scal[p.name], dtype=np.float64), p, el, path)
    return res, pos


# ----------------------------------------------------------------------------- mesh
def read_ply(path) -> RawMesh:
    """Read a PLY file (any encoding) into a :class:`RawMesh` in file face order.

    Vertex ``x y z`` are the positions, ``nx ny nz`` (or ``normal_x ...``) the authored normals;
    every other scalar vertex property is kept in ``vertex_attributes`` under its own name and
    type (``red``, ``green``, ``blue``, ``alpha``, ``s``, ``t``, ``quality`` ...). The face list
    property ``vertex_indices`` (or ``vertex_index``, or the face element's only list) gives
    the polygons, triangulated in place (:func:`~meshtool.io.polygons.triangulate_polygons`).

    Raises
    ------
    BadFileError
        Not PLY, bad header, data shorter than the header's counts, no vertex/face element,
        a face with fewer than 3 corners or an index outside ``[0, V)``.
    """
    data = read_bytes(path)
    warnings: list[str] = []
    fmt, elements, body_start = _parse_header(data, path, warnings)
    if fmt == "ascii":
        els = _read_ascii(data, body_start, elements, path, warnings)
    else:
        els = _read_binary(data, body_start, elements, "<" if "little" in fmt else ">",
                           path, warnings)
    vert = els.get("vertex")
    if vert is None:
        raise BadFileError("PLY file has no 'vertex' element", path)
    for c in "xyz":
        if c not in vert or isinstance(vert[c], tuple):
            raise BadFileError(f"PLY vertex element has no scalar property {c!r}", path)
    vertices = np.column_stack([vert[c].astype(np.float64) for c in "xyz"])
    normals = None
    used = {"x", "y", "z"}
    for names in _NORMAL_NAMES:
        if all(n in vert and not isinstance(vert[n], tuple) for n in names):
            normals = np.column_stack([vert[n].astype(np.float64) for n in names])
            used.update(names)
            break
    attrs = {k: np.array(v) for k, v in vert.items() if k not in used and not isinstance(v, tuple)}

    face = els.get("face")
    if face is None:
        raise BadFileError(f"PLY file has no 'face' element ({len(vertices)} vertices only)", path)
    lists = [k for k, v in face.items() if isinstance(v, tuple)]
    key = next((k for k in ("vertex_indices", "vertex_index") if k in lists),
               lists[0] if len(lists) == 1 else None)
    if key is None:
        raise BadFileError("PLY face element has no 'vertex_indices' list property", path)
    counts, flat = face[key]
    flat = flat.astype(np.int64).reshape(-1)   # one copy, from a view of the file's bytes
    faces, face_polygon = _polygons_to_triangles(vertices, counts, flat, path, "PLY face")
    for el in elements:
        if el.name not in ("vertex", "face"):
            warnings.append(f"PLY element {el.name!r} ({el.count} rows) ignored")
    return RawMesh(vertices=vertices, faces=faces, normals=normals, format="ply", path=str(path),
                   vertex_attributes=attrs, warnings=warnings, face_polygon=face_polygon)


def _polygons_to_triangles(vertices, counts, flat, path, what):
    """Validate polygon corners and triangulate them in place (shared by PLY and OFF); ``flat``
    is the reader's own int64 array, handed over (the faces may be a view of it)."""
    counts = np.asarray(counts, dtype=np.int64)
    small = np.flatnonzero(counts < 3)
    if len(small):
        raise BadFileError(f"{len(small)} {what}s with fewer than 3 corners (first: {what} "
                           f"{small[0]} has {counts[small[0]]})", path)
    if len(flat) and (int(flat.min()) < 0 or int(flat.max()) >= len(vertices)):
        bad = np.flatnonzero((flat < 0) | (flat >= len(vertices)))
        poly = int(np.searchsorted(np.cumsum(counts), bad[0], side="right"))
        raise BadFileError(f"{len(bad)} {what} vertex indices outside [0, {len(vertices)}) "
                           f"(first: {what} {poly} uses {flat[bad[0]]})", path)
    return triangulate_polygons(vertices, counts, flat, reuse_flat=True)
