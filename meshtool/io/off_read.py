"""OFF reader: ascii (OFF, COFF, NOFF, CNOFF, STOFF ...) and binary ("OFF BINARY") with numpy.

trimesh cannot read binary OFF (pmp/beetle.off fails) and triangulates mixed polygons out of
order, so both are parsed here. Binary OFF as written by PMP (little-endian ``int32`` counts,
``float32`` coordinates, then per face ``int32 n`` and ``n`` ``int32`` indices) and as
specified by Geomview (big-endian, and each face followed by an ``int32`` colour count and
that many ``float32``) are both accepted: the layout whose size matches the file is used.
pymeshlab reads the same file with the same counts (checked in the tests).
"""

from __future__ import annotations

import re

import numpy as np

from ..errors import BadFileError
from .base import RawMesh, decode_text, parse_numbers, read_bytes
from .ply_read import _polygons_to_triangles

__all__ = ["read_off"]

_KEYWORD = re.compile(r"^(ST)?(C)?(N)?(4)?(n)?OFF$")


def read_off(path) -> RawMesh:
    """Read an OFF file into a :class:`RawMesh` in file face order.

    ``NOFF`` vertex normals become ``normals``; ``COFF`` vertex colours
    ``vertex_attributes["color"]`` (V, 3 or 4); ``STOFF`` texture coordinates
    ``vertex_attributes["texcoord"]``. Per-face colours are ignored.

    Raises
    ------
    BadFileError
        Not OFF, counts missing or larger than the data, a bad number, a face with fewer than
        3 corners or an index outside ``[0, V)``.
    """
    data = read_bytes(path)
    warnings: list[str] = []
    head = data[:64].lstrip()
    m = re.match(rb"([A-Za-z0-9]*OFF)[ \t]+BINARY[ \t]*\r?\n", head)
    if m:
        kw = m.group(1).decode()
        start = data.index(b"BINARY") + len(b"BINARY")
        start = data.index(b"\n", start) + 1
        return _read_binary(data, start, kw, path, warnings)
    return _read_ascii(data, path, warnings)


def _vertex_layout(kw: str, path):
    m = _KEYWORD.match(kw)
    if m is None:
        raise BadFileError(f"not an OFF file (first keyword {kw[:20]!r})", path)
    st, c, n, four, ndim = m.groups()
    if four or ndim:
        raise BadFileError(f"{kw} (4D / n-dimensional OFF) is not supported", path)
    return bool(st), bool(c), bool(n)


def _read_ascii(data, path, warnings) -> RawMesh:
    text = decode_text(data, path, warnings)
    if "#" in text:
        text = re.sub(r"#[^\n]*", "", text)
    lines = [ln for ln in text.splitlines() if ln and not ln.isspace()]
    if not lines:
        raise BadFileError("not an OFF file (no content)", path)
    first = lines[0].split()
    has_st, has_c, has_n = _vertex_layout(first[0], path)
    rest = first[1:]
    li = 1
    if not rest:
        if len(lines) < 2:
            raise BadFileError("OFF file has no vertex/face counts", path)
        rest = lines[1].split()
        li = 2
    try:
        nv, nf = int(rest[0]), int(rest[1])
    except (ValueError, IndexError):
        raise BadFileError(f"OFF counts line is not 'nvertices nfaces nedges': "
                           f"{' '.join(rest)[:60]!r}", path) from None
    if nv < 0 or nf < 0 or li + nv + nf > len(lines):
        raise BadFileError(f"OFF data truncated: header declares {nv} vertices and {nf} faces, "
                           f"the file has {max(len(lines) - li, 0)} data lines", path)
    ncol = 3 + 3 * has_n
    vals = _fixed_rows(lines[li:li + nv], ncol)
    if vals is None:
        raise BadFileError(f"OFF vertex records are not {ncol} numbers each", path)
    k = vals.shape[1]
    vertices = np.ascontiguousarray(vals[:, :3])
    normals = vals[:, 3:6].copy() if has_n else None
    attrs = {}
    col = ncol
    if has_c:
        nc = min(k - col, 4)
        if nc >= 3:
            attrs["color"] = vals[:, col:col + nc].copy()
            col += nc
    if has_st and k - col >= 2:
        attrs["texcoord"] = vals[:, col:col + 2].copy()

    counts, flat = _face_rows(lines[li + nv:li + nv + nf], path)
    if li + nv + nf < len(lines):
        warnings.append(f"{len(lines) - li - nv - nf} lines after the last OFF face ignored")
    faces, face_polygon = _polygons_to_triangles(vertices, counts, flat, path, "OFF face")
    return RawMesh(vertices=vertices, faces=faces, normals=normals, format="off",
                   path=str(path), vertex_attributes=attrs, warnings=warnings,
                   face_polygon=face_polygon)


def _fixed_rows(rows, ncol):
    """(n, k) float64 of text rows with at least ncol numbers each (k = the smallest count)."""
    n = len(rows)
    if n == 0:
        return np.zeros((0, ncol))
    try:
        flat = parse_numbers(" ".join(rows))
        if len(flat) == n * ncol:
            return flat.reshape(n, ncol)
        split = [r.split() for r in rows]
        k = min(len(r) for r in split)
        if k < ncol:
            return None
        return parse_numbers(" ".join(" ".join(r[:k]) for r in split)).reshape(n, k)
    except ValueError:
        return None


def _face_rows(rows, path):
    """(counts, flat) of OFF face records ``n i1 ... in [colour]``."""
    nf = len(rows)
    try:
        if nf:
            flat = parse_numbers(" ".join(rows))
            k = int(flat[0]) if len(flat) else 0
            width = len(flat) // nf if len(flat) % nf == 0 else 0
            if k >= 3 and width >= 1 + k:
                table = flat.reshape(nf, width)
                if bool(np.all(table[:, 0] == k)) and bool(np.all(table[:, 1:1 + k] % 1 == 0)):
                    return np.full(nf, k, np.int64), table[:, 1:1 + k].astype(np.int64).reshape(-1)
    except ValueError:
        pass
    counts = np.empty(nf, dtype=np.int64)
    parts = []
    try:
        for i, line in enumerate(rows):
            t = line.split()
            n = int(t[0])
            if n < 0 or len(t) < 1 + n:
                raise BadFileError(f"OFF face {i} declares {n} corners but lists {len(t) - 1} "
                                   "values", path)
            counts[i] = n
            parts.append(" ".join(t[1:1 + n]))
        flat = parse_numbers(" ".join(parts), np.int64)
        if len(flat) != int(counts.sum()):     # a stray token ('-') is skipped by the parser
            raise ValueError("corner count mismatch")
    except ValueError:
        raise BadFileError("OFF face records must be integers 'n i1 ... in'", path) from None
    return counts, flat


def _read_binary(data, start, kw, path, warnings) -> RawMesh:
    has_st, has_c, has_n = _vertex_layout(kw, path)
    if has_c:
        raise BadFileError("binary COFF is not supported (only OFF/NOFF/STOFF BINARY)", path)
    ncol = 3 + 3 * has_n + 2 * has_st
    last_err = None
    for endian in ("<", ">"):
        i4 = np.dtype(endian + "i4")
        if start + 12 > len(data):
            raise BadFileError("binary OFF truncated in its counts", path)
        nv, nf, _ = (int(x) for x in np.frombuffer(data, i4, 3, start))
        vbytes = nv * ncol * 4
        if nv < 0 or nf < 0 or start + 12 + vbytes > len(data):
            last_err = (f"binary OFF data truncated or not binary OFF: header declares {nv} "
                        f"vertices and {nf} faces in {len(data)} bytes")
            continue
        vals = np.frombuffer(data, endian + "f4", nv * ncol, start + 12).reshape(nv, ncol)
        fstart = start + 12 + vbytes
        got = _binary_faces(data, fstart, nf, i4)
        if got is None:
            last_err = (f"binary OFF face data does not match the header's {nf} faces "
                        "(truncated or corrupt)")
            continue
        counts, flat, end = got
        if end < len(data):
            warnings.append(f"{len(data) - end} bytes after the last OFF face ignored")
        vertices = vals[:, :3].astype(np.float64)
        normals = vals[:, 3:6].astype(np.float64) if has_n else None
        attrs = {}
        if has_st:
            attrs["texcoord"] = vals[:, ncol - 2:].astype(np.float64)
        faces, face_polygon = _polygons_to_triangles(vertices, counts, flat, path, "OFF face")
        return RawMesh(vertices=vertices, faces=faces, normals=normals, format="off",
                       path=str(path), vertex_attributes=attrs, warnings=warnings,
                       face_polygon=face_polygon)
    raise BadFileError(last_err, path)


def _binary_faces(data, pos, nf, i4):
    """(counts, flat, end) of binary OFF faces, PMP layout or Geomview layout, else None."""
    avail = (len(data) - pos) // 4
    words = np.frombuffer(data, i4, avail, pos)
    if nf == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), pos
    if avail == 0:
        return None
    k = int(words[0])
    # fast path: every face has k corners (PMP: n + k indices; Geomview: + colour count 0)
    for stride, colour in ((1 + k, False), (2 + k, True)):
        if k >= 3 and nf * stride <= avail:
            rows = words[:nf * stride].reshape(nf, stride)
            if bool(np.all(rows[:, 0] == k)) and (not colour or bool(np.all(rows[:, -1] == 0))):
                return (np.full(nf, k, np.int64), rows[:, 1:1 + k].reshape(-1).astype(np.int64),
                        pos + 4 * nf * stride)
    for colour in (False, True):       # general walk (mixed polygon sizes)
        counts = np.empty(nf, np.int64)
        parts = []
        w = 0
        ok = True
        for i in range(nf):
            if w >= avail:
                ok = False
                break
            n = int(words[w])
            if n < 0 or w + 1 + n + colour > avail:
                ok = False
                break
            counts[i] = n
            parts.append(words[w + 1:w + 1 + n])
            w += 1 + n
            if colour:
                nc = int(words[w])
                if nc < 0 or nc > 4:
                    ok = False
                    break
                w += 1 + nc
        if ok and (colour or w == avail):
            flat = np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, np.int64)
            return counts, flat, pos + 4 * w
    return None
