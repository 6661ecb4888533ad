"""OFF reader: ascii (OFF, COFF, NOFF, CNOFF, STOFF ...) and binary ("OFF BINARY") with numpy.

ASCII OFF is read as a stream of tokens, as libigl and CGAL read it: the keyword, then the
counts (on the keyword's line, even glued to it as in ``OFF8 6 12``, or on the next line),
then each vertex record (its numbers, then the rest of the line: colours), then each face
record (``n``, ``n`` indices, then the rest of the line: a colour). Leading whitespace, ``#``
comments and records that span lines (libigl's tutorial data writes ``4 887`` / ``46`` /
``888`` / ``0``) are fine. The usual one-record-a-line file takes a vectorized path.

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

from ..asset import Asset, Attribute, Provenance
from ..errors import BadFileError
from ..resolve import read_file_bytes
from .base import decode_text, parse_numbers
from .polygons import validated_triangles

__all__ = ["read_off"]

_KEYWORD = re.compile(r"(ST)?(C)?(N)?(4)?(n)?OFF")


def read_off(path, resolver=None) -> Asset:
    """Read an OFF file into an :class:`~meshtool.asset.Asset` in file face order.

    ``NOFF`` vertex normals become ``normals``; ``COFF`` vertex colours the vertex attribute
    ``color`` (V, 3 or 4); ``STOFF`` texture coordinates ``texcoord``; face colours (the
    numbers after a face's indices, when every face has the same count) the face attribute
    ``color``; ``#`` comments the asset's comments.

    Raises
    ------
    BadFileError
        Not OFF, counts missing or larger than the data, a bad number, a face with fewer than
        3 corners or an index outside ``[0, V)``.
    """
    data = read_file_bytes(path)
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
    m = _KEYWORD.fullmatch(kw)
    if m is None:
        raise BadFileError(f"not an OFF file (first keyword {kw[:20]!r})", path)
    st, c, n, four, ndim = m.groups()
    if four or ndim:
        raise BadFileError(f"{kw} (4D / n-dimensional OFF) is not supported", path)
    return bool(st), bool(c), bool(n)


class _Irregular(Exception):
    """The one-record-a-line layout does not hold: read the file as a token stream."""


def _read_ascii(data, path, warnings) -> Asset:
    text = decode_text(data, path, warnings)
    comments = ()
    if "#" in text:
        comments = tuple(("comment", c.strip()) for c in re.findall(r"#([^\n]*)", text)
                         if c.strip())
        text = re.sub(r"#[^\n]*", "", text)
    lines = [ln.strip() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln]
    if not lines:
        raise BadFileError("not an OFF file (no content)", path)
    m = _KEYWORD.match(lines[0])
    if m is None:
        raise BadFileError(f"not an OFF file (first keyword {lines[0].split()[0][:20]!r})", path)
    has_st, has_c, has_n = _vertex_layout(m.group(0), path)
    rest = lines[0][m.end():].split()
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
    if nv < 0 or nf < 0:
        raise BadFileError(f"OFF counts are negative ({nv} vertices, {nf} faces)", path)
    body = lines[li:]
    if len(rest) > 3:                  # the first record shares the counts line
        body = [" ".join(rest[3:])] + body
    ncol = 3 + 3 * has_n
    try:
        got = _by_lines(body, nv, nf, ncol, path)
    except _Irregular:
        got = _by_tokens(body, nv, nf, ncol, path)
    vals, v_extra, counts, flat, f_extra, n_used = got
    if n_used < len(body):
        warnings.append(f"{len(body) - n_used} lines after the last OFF face ignored")
    vertices = np.ascontiguousarray(vals[:, :3])
    normals = vals[:, 3:6].copy() if has_n else None
    attributes = []
    col = 0
    if has_c and v_extra is not None:
        nc = min(v_extra.shape[1], 4)
        if nc >= 3:
            attributes.append(Attribute("color", "vertex", v_extra[:, :nc].copy(), kind="color"))
            col = nc
    if has_st and v_extra is not None and v_extra.shape[1] - col >= 2:
        attributes.append(Attribute("texcoord", "vertex", v_extra[:, col:col + 2].copy(),
                                    kind="uv"))
    if f_extra is not None and f_extra.shape[1] in (1, 3, 4):
        kind = "color" if f_extra.shape[1] in (3, 4) else "scalar"
        attributes.append(Attribute("color" if kind == "color" else "face_value", "face",
                                    f_extra, kind=kind))
    faces, face_polygon = validated_triangles(vertices, counts, flat, path, "OFF face")
    all_tri = bool(np.all(counts == 3))
    return Asset(vertices=vertices, faces=faces, normals=normals,
                 provenance=Provenance(path=str(path), format="off", encoding="ascii"),
                 position_dtype=np.float64, attributes=tuple(attributes), comments=comments,
                 face_records=len(counts), warnings=warnings,
                 _face_polygon=None if all_tri else face_polygon)


def _truncated(nv, nf, have, path):
    return BadFileError(f"OFF data truncated: header declares {nv} vertices and {nf} faces, "
                        f"the file has {max(have, 0)} data lines", path)


def _fixed_rows(rows, ncol):
    """(n, k) float64 of text rows with at least ncol numbers each (k = the smallest count),
    or None."""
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


def _by_lines(body, nv, nf, ncol, path):
    """One record a line (the usual file): (vertex values, vertex extras, counts, flat,
    face extras, lines used). Raises _Irregular when the file does not follow it."""
    if nv + nf > len(body):
        raise _Irregular
    vals = _fixed_rows(body[:nv], ncol)
    if vals is None:
        raise _Irregular
    v_extra = vals[:, ncol:] if vals.shape[1] > ncol else None
    counts, flat, f_extra = _face_rows(body[nv:nv + nf], path)
    return vals[:, :ncol], v_extra, counts, flat, f_extra, nv + nf


def _face_rows(rows, path):
    """(counts, flat, extras or None) of face lines ``n i1 ... in [colour]``."""
    nf = len(rows)
    try:
        if nf:
            flat = parse_numbers(" ".join(rows))
            k = int(flat[0]) if len(flat) else 0
            width = len(flat) // nf if len(flat) % nf == 0 else 0
            if k >= 3 and width >= 1 + k:
                table = flat.reshape(nf, width)
                if bool(np.all(table[:, 0] == k)) and bool(np.all(table[:, 1:1 + k] % 1 == 0)):
                    extra = table[:, 1 + k:].copy() if width > 1 + k else None
                    return (np.full(nf, k, np.int64),
                            table[:, 1:1 + k].astype(np.int64).reshape(-1), extra)
    except ValueError:
        pass
    counts = np.empty(nf, dtype=np.int64)
    parts, extras = [], []
    for i, line in enumerate(rows):
        t = line.split()
        try:
            n = int(t[0])
        except ValueError:
            raise BadFileError("OFF face records must be integers 'n i1 ... in' (face "
                               f"{i}: {t[0][:20]!r})", path) from None
        if n < 0 or len(t) < 1 + n:
            raise _Irregular
        counts[i] = n
        parts.append(" ".join(t[1:1 + n]))
        extras.append(t[1 + n:])
    try:
        flat = parse_numbers(" ".join(parts), np.int64)
        if len(flat) != int(counts.sum()):     # a stray token ('-') is skipped by the parser
            raise ValueError("corner count mismatch")
    except ValueError:
        raise BadFileError("OFF face records must be integers 'n i1 ... in'", path) from None
    return counts, flat, _same_width(extras)


def _same_width(extras):
    widths = {len(e) for e in extras}
    if len(widths) != 1 or widths == {0}:
        return None
    try:
        return np.array([[float(x) for x in e] for e in extras], dtype=np.float64)
    except ValueError:
        return None


def _by_tokens(body, nv, nf, ncol, path):
    """The libigl / CGAL reading: records are tokens, whatever the lines; the rest of the line
    after a record's last token is its extras (colours)."""
    toks = [ln.split() for ln in body]
    li, ti = 0, 0

    def take(n, what):
        nonlocal li, ti
        out = []
        while len(out) < n:
            if li >= len(toks):
                raise _truncated(nv, nf, len(body), path)
            room = toks[li][ti:ti + n - len(out)]
            out.extend(room)
            ti += len(room)
            if ti >= len(toks[li]) and len(out) < n:
                li, ti = li + 1, 0
        return out

    def rest_of_line():
        nonlocal li, ti
        if li >= len(toks):
            return []
        extra = toks[li][ti:]
        li, ti = li + 1, 0
        return extra

    vals = np.empty((nv, ncol))
    v_extras = []
    for i in range(nv):
        try:
            vals[i] = [float(x) for x in take(ncol, "vertex")]
        except ValueError:
            raise BadFileError(f"OFF vertex {i}: not a number", path) from None
        v_extras.append(rest_of_line())
    counts = np.empty(nf, dtype=np.int64)
    parts, f_extras = [], []
    for i in range(nf):
        try:
            n = int(take(1, "face")[0])
            if n < 0:
                raise ValueError
            idx = [int(x) for x in take(n, "face")]
        except ValueError:
            raise BadFileError(f"OFF face records must be integers 'n i1 ... in' (face {i})",
                               path) from None
        counts[i] = n
        parts.append(idx)
        f_extras.append(rest_of_line())
    flat = np.fromiter((x for p in parts for x in p), dtype=np.int64, count=int(counts.sum()))
    v_extra = _same_width(v_extras)
    return vals, v_extra, counts, flat, _same_width(f_extras), li + (1 if ti else 0)


def _read_binary(data, start, kw, path, warnings) -> Asset:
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
        attributes = ()
        if has_st:
            attributes = (Attribute("texcoord", "vertex", vals[:, ncol - 2:].astype("<f4"),
                                    kind="uv"),)
        faces, face_polygon = validated_triangles(vertices, counts, flat, path, "OFF face")
        all_tri = bool(np.all(counts == 3))
        return Asset(vertices=vertices, faces=faces, normals=normals,
                     provenance=Provenance(path=str(path), format="off", encoding="binary"),
                     position_dtype=np.float32, attributes=attributes,
                     face_records=len(counts), warnings=warnings,
                     _face_polygon=None if all_tri else face_polygon)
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
