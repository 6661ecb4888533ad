"""Wavefront OBJ reader (numpy; file face order kept exactly).

Why not trimesh's reader: it groups faces by ``usemtl`` material (and pops chunks in reverse
order), puts the triangles of mixed triangle/quad chunks before the quads, and with
``maintain_order=True`` assigns one (median) normal index per vertex instead of splitting
corners. All of these break the face order or the authored normals.

This reader:

* decodes UTF-8, else Latin-1 with a warning (obj/assimp/regr01 has a 0xE6 byte);
* resolves positive and negative (relative) ``v/vt/vn`` indices, checks them against the
  counts, and names the line of the first bad one;
* splits a file vertex into one vertex per distinct ``(v, vt, vn)`` it is used with: the
  first kept at the file's index, the others appended after the file's vertices
  (``RawMesh.vertex_file_index`` tells which file vertex each came from);
* triangulates polygons in place (:func:`~meshtool.io.polygons.triangulate_polygons`).
"""

from __future__ import annotations

import numpy as np

from ..errors import BadFileError
from .base import RawMesh, decode_text, read_bytes
from .polygons import triangulate_polygons

__all__ = ["read_obj"]

_WS = (" ", "\t")


def _rows(lines, what, path, min_cols):
    """(n, k) float64 from text rows (k = the smallest column count, at least min_cols)."""
    if not lines:
        return None
    rows = [s.split() for s in lines]
    k = min(len(r) for r in rows)
    if k < min_cols:
        bad = next(i for i, r in enumerate(rows) if len(r) < min_cols)
        raise BadFileError(f"OBJ {what} record {bad + 1} has {len(rows[bad])} values, "
                           f"needs {min_cols}", path)
    if any(len(r) != k for r in rows):
        rows = [r[:k] for r in rows]
    try:
        return np.array(rows).astype(np.float64)
    except ValueError:
        for i, r in enumerate(rows):
            for t in r:
                try:
                    float(t)
                except ValueError:
                    raise BadFileError(f"OBJ {what} record {i + 1}: not a number: {t[:40]!r}",
                                       path) from None
        raise


def _corner_fields(corners, path, f_lineno, counts):
    """(N, 3) int64 raw OBJ indices v, vt, vn per corner (0 where a field is absent)."""
    n = len(corners)
    slashes = np.fromiter((t.count("/") for t in corners), dtype=np.int64, count=n)
    try:
        if n and bool(np.all(slashes == 0)):
            v = np.array(corners).astype(np.int64)
            return np.column_stack([v, np.zeros(n, np.int64), np.zeros(n, np.int64)])
        if n and bool(np.all(slashes == slashes[0])) and slashes[0] in (1, 2):
            k = int(slashes[0]) + 1
            s = " ".join(corners).replace("//", "/0/").replace("/", " ").split()
            if len(s) == k * n:
                a = np.array(s).astype(np.int64).reshape(n, k)
                if k == 2:
                    a = np.column_stack([a, np.zeros(n, np.int64)])
                return a
        out = np.zeros((n, 3), dtype=np.int64)
        for i, t in enumerate(corners):
            parts = t.split("/")
            if len(parts) > 3:
                raise ValueError(t)
            for j, q in enumerate(parts):
                if q:
                    out[i, j] = int(q)
        return out
    except ValueError:
        for i, t in enumerate(corners):
            parts = t.split("/")
            ok = 1 <= len(parts) <= 3 and parts[0] != ""
            for q in parts:
                try:
                    if q:
                        int(q)
                except ValueError:
                    ok = False
            if not ok:
                face = int(np.searchsorted(np.cumsum(counts), i, side="right"))
                raise BadFileError(f"OBJ line {f_lineno[face]}: bad face corner {t[:40]!r}",
                                   path) from None
        raise


def _resolve(raw, base, total, what, path, f_lineno, counts, optional):
    """0-based indices from OBJ 1-based / negative-relative ones; -1 where absent (optional)."""
    idx = np.where(raw > 0, raw - 1, base + raw)
    absent = raw == 0
    if optional:
        idx[absent] = -1
        bad = ~absent & ((idx < 0) | (idx >= total))
    else:
        bad = absent | (idx < 0) | (idx >= total)
    if bool(bad.any()):
        first = int(np.flatnonzero(bad)[0])
        face = int(np.searchsorted(np.cumsum(counts), first, side="right"))
        raise BadFileError(
            f"{int(bad.sum())} face corners reference a {what} outside the file's {total} "
            f"{what} records (first: line {f_lineno[face]}, index {int(raw[first])})", path)
    return idx


def read_obj(path) -> RawMesh:
    """Read a Wavefront OBJ file into a :class:`RawMesh` in file face order.

    ``v`` gives positions (and ``vertex_attributes["color"]`` (V, 3) when every ``v`` line
    has at least 6 values), ``vn`` the authored normals (per corner in OBJ: vertices are split
    so normals are per vertex; vertices whose corners name no ``vn`` get NaN normals), ``vt``
    ``vertex_attributes["texcoord"]`` (V, 2 or 3; NaN where absent). ``l``/``p`` elements are
    ignored (counted in ``warnings``). Faces: ``f`` (and the old ``fo``).

    Raises
    ------
    BadFileError
        A bad number or face corner, an index 0 or outside the file's records (the message
        gives the line), or a face with fewer than 3 corners.
    """
    data = read_bytes(path)
    warnings: list[str] = []
    text = decode_text(data, path, warnings)
    if "\\" in text:
        text = text.replace("\\\r\n", " ").replace("\\\n", " ")
    v_lines, vt_lines, vn_lines = [], [], []
    f_payload, f_lineno, f_base = [], [], []
    n_other = {"l": 0, "p": 0}
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line:
            continue
        c = line[0]
        if c in _WS:
            line = line.lstrip()
            if not line:
                continue
            c = line[0]
        if c == "#":
            continue
        if "#" in line:
            line = line.split("#", 1)[0]
        if c == "v":
            c1 = line[1:2]
            if c1 in _WS:
                v_lines.append(line[2:])
            elif c1 == "t" and line[2:3] in _WS:
                vt_lines.append(line[3:])
            elif c1 == "n" and line[2:3] in _WS:
                vn_lines.append(line[3:])
        elif c == "f":
            if line[1:2] in _WS:
                payload = line[2:]
            elif line[1:2] == "o" and line[2:3] in _WS:
                payload = line[3:]
            else:
                continue
            f_payload.append(payload)
            f_lineno.append(lineno)
            f_base.append((len(v_lines), len(vt_lines), len(vn_lines)))
        elif c in n_other and line[1:2] in _WS:
            n_other[c] += 1

    v = _rows(v_lines, "v", path, 3)
    if v is None:
        raise BadFileError("OBJ file has no vertices ('v' lines)", path)
    color = v[:, 3:6] if v.shape[1] >= 6 else None
    v = np.ascontiguousarray(v[:, :3])
    vt = _rows(vt_lines, "vt", path, 1)
    vn = _rows(vn_lines, "vn", path, 3)
    if vt is not None:
        vt = vt[:, :3] if vt.shape[1] >= 3 and np.any(vt[:, 2:3] != 0) else vt[:, :2]
    if vn is not None:
        vn = vn[:, :3]
    if not f_payload:
        raise BadFileError(f"OBJ file has no faces ('f' lines; {len(v)} vertices)", path)

    counts = np.empty(len(f_payload), dtype=np.int64)
    corners: list[str] = []
    for i, s in enumerate(f_payload):
        t = s.split()
        counts[i] = len(t)
        corners.extend(t)
    small = np.flatnonzero(counts < 3)
    if len(small):
        raise BadFileError(f"{len(small)} OBJ faces with fewer than 3 corners (first: line "
                           f"{f_lineno[small[0]]})", path)
    raw = _corner_fields(corners, path, f_lineno, counts)
    base = np.repeat(np.asarray(f_base, dtype=np.int64).reshape(-1, 3), counts, axis=0)
    cv = _resolve(raw[:, 0], base[:, 0], len(v), "vertex (v)", path, f_lineno, counts, False)
    ct = _resolve(raw[:, 1], base[:, 1], 0 if vt is None else len(vt), "texture coordinate (vt)",
                  path, f_lineno, counts, True)
    cn = _resolve(raw[:, 2], base[:, 2], 0 if vn is None else len(vn), "normal (vn)",
                  path, f_lineno, counts, True)

    has_t = bool((ct >= 0).any())
    has_n = bool((cn >= 0).any())
    normals = None
    attrs = {}
    vertex_file_index = None
    if not has_t and not has_n:
        corner_vertex = cv
        vertices = v
        if color is not None:
            attrs["color"] = color
    else:
        nt = (0 if vt is None else len(vt)) + 1
        nn = (0 if vn is None else len(vn)) + 1
        if len(v) * nt * nn < 2 ** 62:
            key = (cv * nt + (ct + 1)) * nn + (cn + 1)
            uniq, inv = np.unique(key, return_inverse=True)
            u_v, rem = np.divmod(uniq, nt * nn)
            u_t, u_n = np.divmod(rem, nn)
            u_t, u_n = u_t - 1, u_n - 1
        else:   # pragma: no cover - astronomically many records
            uniq, inv = np.unique(np.column_stack([cv, ct, cn]), axis=0, return_inverse=True)
            u_v, u_t, u_n = uniq.T
        inv = inv.reshape(-1)
        first = np.ones(len(uniq), dtype=bool)
        first[1:] = u_v[1:] != u_v[:-1]
        new_id = np.empty(len(uniq), dtype=np.int64)
        new_id[first] = u_v[first]
        n_extra = int((~first).sum())
        new_id[~first] = len(v) + np.arange(n_extra)
        corner_vertex = new_id[inv]
        vertex_file_index = np.concatenate([np.arange(len(v)), u_v[~first]])
        vertices = v[vertex_file_index]
        if has_n:
            normals = np.full((len(vertices), 3), np.nan)
            m = u_n >= 0
            normals[new_id[m]] = vn[u_n[m]]
        if has_t:
            tex = np.full((len(vertices), vt.shape[1]), np.nan)
            m = u_t >= 0
            tex[new_id[m]] = vt[u_t[m]]
            attrs["texcoord"] = tex
        if color is not None:
            attrs["color"] = color[vertex_file_index]
        if n_extra:
            warnings.append(f"{n_extra} vertices added by splitting file vertices used with "
                            "different vt/vn")
    n_missing_vn = int((cn < 0).sum()) if has_n else 0
    if n_missing_vn:
        warnings.append(f"{n_missing_vn} face corners have no vn (their normal is NaN)")
    corner_pos = vertices[corner_vertex]
    tri, face_polygon = triangulate_polygons(corner_pos, counts, np.arange(len(corner_vertex)))
    faces = corner_vertex[tri]
    if any(n_other.values()):
        warnings.append(f"{n_other['l']} line (l) and {n_other['p']} point (p) elements ignored")
    return RawMesh(vertices=vertices, faces=faces, normals=normals, format="obj", path=str(path),
                   vertex_attributes=attrs, warnings=warnings, face_polygon=face_polygon,
                   vertex_file_index=vertex_file_index)
