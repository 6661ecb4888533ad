"""PLY elements (ascii, binary_little_endian, binary_big_endian) with numpy: the header and
every element's properties, scalar and list, of any type.

Why not trimesh's reader: it puts the triangles of a mixed triangle/quad file before the
quads (``trimesh.geometry.triangulate_quads``), which breaks face order, and its binary reader
rejects lists of varying length (mixed polygons). plyfile rejects headers with stray text lines
(ply/assimp/Wuson.ply). This reader:

* parses the header leniently (stray lines are skipped with a warning; ``float32``/``uint8``
  style type names are accepted; trailing spaces ignored), keeping ``comment`` and
  ``obj_info`` lines in order;
* reads binary elements with one ``np.frombuffer`` of a structured dtype when every list of
  an element has the same length as in its first row (the usual all-triangle case), else
  finds the rows with a light loop (one list of varying length) or walks them;
* reads ascii bodies as one token stream (the same fixed-length fast path);
* checks the header's counts against the data (truncated data is an error, extra data a
  warning); errors name the element, the row and the property.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field

import numpy as np

from ..errors import BadFileError
from .base import is_number, parse_numbers

__all__ = ["PlyHeader", "parse_header", "read_elements", "PLY_TYPES"]

PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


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


@dataclass
class PlyHeader:
    """A parsed PLY header: ``format`` (ascii / binary_little_endian / binary_big_endian),
    ``elements`` in order, ``comments`` as (keyword, text) in order, ``body_start`` (bytes)."""

    format: str
    elements: list
    comments: list
    body_start: int


def parse_header(data: bytes, path, warnings) -> PlyHeader:
    """Parse the header of a PLY file's bytes.

    Raises
    ------
    BadFileError
        No ``ply`` line, no ``end_header``, no or an unknown format, a bad element or
        property line (the message gives the header line), a duplicate property.
    """
    m = re.search(rb"(?:^|\n)end_header[ \t]*(\r?\n|$)", data[:1 << 20])
    if m is None:
        raise BadFileError("PLY header has no end_header line (truncated or not a PLY file)", path)
    header = data[:m.start() + 1].decode("latin-1").splitlines()
    body_start = m.end()
    if not header or header[0].strip() != "ply":
        raise BadFileError("not a PLY file (first line is not 'ply')", path)
    fmt = None
    elements: list[_Element] = []
    comments: list = []
    for lineno, raw in enumerate(header[1:], start=2):
        tok = raw.split()
        if not tok:
            continue
        if tok[0] in ("comment", "obj_info"):
            text = raw.lstrip()[len(tok[0]):]
            comments.append((tok[0], text[1:] if text[:1] in (" ", "\t") else text))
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
                    prop = _Prop(name, PLY_TYPES[it], PLY_TYPES[ct])
                    if prop.count_dtype[0] == "f":
                        raise KeyError(ct)
                else:
                    _, t, name = tok
                    prop = _Prop(name, PLY_TYPES[t])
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
    return PlyHeader(fmt, elements, comments, body_start)


def read_elements(data: bytes, header: PlyHeader, path, warnings) -> dict:
    """Every element's data: ``{element: {property: array or (counts, flat values)}}``.

    Scalar properties are (count,) arrays of their type (views into ``data`` for binary
    files where possible); list properties are ``(counts (count,) int64, values)`` with
    ``values`` (count, k) when every list has k entries, else flat.
    """
    if header.format == "ascii":
        return _read_ascii(data, header.body_start, header.elements, path, warnings)
    return _read_binary(data, header.body_start, header.elements,
                        "<" if "little" in header.format else ">", path, warnings)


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
        bad = next((t for t in body.split() if not is_number(t)), b"?")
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


def _number(x) -> str:
    """A value for a message: a plain Python number, never a numpy repr."""
    x = float(x)
    return str(int(x)) if x.is_integer() else repr(x)


def _cast(values: np.ndarray, p: _Prop, el, path, row_of=None) -> np.ndarray:
    """float64 text values to the property's type (integers must be whole and in range).

    ``row_of(i)`` gives the element row of value ``i`` for messages (default: ``i``)."""
    if p.dtype[0] == "f":
        return values.astype(p.dtype)
    info = np.iinfo(p.dtype)
    bad = ~((values % 1 == 0) & (values >= info.min) & (values <= info.max))
    if bool(bad.any()):
        i = int(np.flatnonzero(bad)[0])
        row = i if row_of is None else row_of(i)
        kind = "not a whole number" if values[i] % 1 else f"outside [{info.min}, {info.max}]"
        raise BadFileError(f"PLY element {el.name!r} row {row} property {p.name!r}: value "
                           f"{_number(values[i])} is {kind} (type {_TYPE_NAME[p.dtype]})", path)
    return values.astype(np.int64).astype(p.dtype)


_TYPE_NAME = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort", "i4": "int",
              "u4": "uint", "f4": "float", "f8": "double"}


def _list_len(x: float, el, path, row: int, p: _Prop) -> int:
    if not (x >= 0 and x % 1 == 0):
        raise BadFileError(f"PLY element {el.name!r} row {row} property {p.name!r}: bad list "
                           f"length {_number(x)}", path)
    return int(x)


def _ascii_fixed_lists(vals, pos, el, path):
    """The element as one table when every row has the layout of its first row, else None."""
    layout = []   # (prop, column, k)
    col = 0
    for p in el.props:
        if p.count_dtype:
            if pos + col >= len(vals):
                return None
            x = vals[pos + col]
            if not (x >= 0 and x % 1 == 0):
                return None                  # not this layout: the walk names the row
            k = int(x)
            layout.append((p, col, k))
            col += 1 + k
        else:
            layout.append((p, col, None))
            col += 1
    need = el.count * col
    if pos + need > len(vals):
        return None
    table = vals[pos:pos + need].reshape(el.count, col)
    for p, c, k in layout:                   # every list has its first row's length
        if k is not None and not bool(np.all(table[:, c] == k)):
            return None
    res = {}
    for p, c, k in layout:
        if k is None:
            res[p.name] = _cast(table[:, c], p, el, path)
        else:
            vals_k = _cast(table[:, c + 1:c + 1 + k].reshape(-1), p, el, path,
                           (lambda i, k=k: i // k) if k else None)
            res[p.name] = (np.full(el.count, k, dtype=np.int64), vals_k.reshape(el.count, k))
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
                k = _list_len(vals[pos], el, path, row, p)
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
            counts = np.asarray(c, dtype=np.int64)
            ends = np.cumsum(counts)
            res[p.name] = (counts, _cast(flat, p, el, path,
                                         lambda i, e=ends: int(np.searchsorted(e, i, "right"))))
        else:
            res[p.name] = _cast(np.asarray(scal[p.name], dtype=np.float64), p, el, path)
    return res, pos


