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
  (``Asset.vertex_file_index`` tells which file vertex each came from);
* triangulates polygons in place (:func:`~meshtool.io.polygons.triangulate_polygons`);
* keeps ``usemtl`` / ``g`` / ``o`` / ``s`` per face (face attributes ``material``, ``group``,
  ``object``, ``smoothing``), the ``mtllib`` materials with their texture maps
  (:mod:`meshtool.io.mtl`, resolved inside the asset root) and the ``#`` comments.
"""

from __future__ import annotations

import re

import numpy as np

from ..asset import Asset, Attribute, Material, Provenance
from ..errors import BadFileError
from ..resolve import Resolver, read_file_bytes
from .base import decode_text, parse_numbers
from .mtl import parse_mtl
from .polygons import triangulate_polygons

__all__ = ["read_obj"]


def _rows(lines, what, path, min_cols):
    """(n, k) float64 from text rows (k = the smallest column count, at least min_cols)."""
    if not lines:
        return None
    n = len(lines)
    try:
        flat = parse_numbers(" ".join(lines))
    except ValueError:
        flat = None
    if flat is not None and len(flat) == min_cols * n:
        return flat.reshape(n, min_cols)
    rows = [s.split() for s in lines]
    k = min(len(r) for r in rows)
    if k < min_cols:
        bad = next(i for i, r in enumerate(rows) if len(r) < min_cols)
        raise BadFileError(f"OBJ {what} record {bad + 1} has {len(rows[bad])} values, "
                           f"needs {min_cols}", path)
    try:
        return parse_numbers(" ".join(" ".join(r[:k]) for r in rows)).reshape(n, k)
    except ValueError:
        for i, r in enumerate(rows):
            for t in r[:k]:
                try:
                    if "_" in t:          # Python's float() takes '1_0', the C parser does not
                        raise ValueError(t)
                    float(t)
                except ValueError:
                    raise BadFileError(f"OBJ {what} record {i + 1}: not a number: {t[:40]!r}",
                                       path) from None
        raise


def _corner_fields(block, counts, path, face_line):
    """(N, 3) int64 raw OBJ indices v, vt, vn per corner (0 where a field is absent).

    ``block`` holds the face payloads one per line, single-space separated."""
    n = int(counts.sum())
    n_slash = block.count("/")
    try:
        if n_slash == 0:
            v = parse_numbers(block, np.int64)
            if len(v) == n:
                return np.column_stack([v, np.zeros((n, 2), np.int64)])
        elif n_slash in (n, 2 * n):
            k = n_slash // n
            # no corner has more than k slashes and the total is k per corner: all have k
            too_many = r"/[^\s/]*/[^\s/]*/" if k == 2 else r"/[^\s/]*/"
            if re.search(too_many, block) is None:
                a = parse_numbers(block.replace("//", "/0/").replace("/", " "), np.int64)
                if len(a) == (k + 1) * n:
                    a = a.reshape(n, k + 1)
                    return a if k == 2 else np.column_stack([a, np.zeros(n, np.int64)])
    except ValueError:
        pass
    corners = block.split()
    out = np.zeros((len(corners), 3), dtype=np.int64)
    for i, t in enumerate(corners):
        parts = t.split("/")
        try:
            if len(parts) > 3 or not parts[0]:
                raise ValueError(t)
            for j, q in enumerate(parts):
                if q:
                    out[i, j] = int(q)
        except ValueError:
            face = int(np.searchsorted(np.cumsum(counts), i, side="right"))
            raise BadFileError(f"OBJ line {face_line(face)}: bad face corner {t[:40]!r}",
                               path) from None
    return out


def _resolve(raw, base, total, what, path, face_line, counts, optional):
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
            f"{what} records (first: line {face_line(face)}, index {int(raw[first])})", path)
    return idx


def _records_before(lines) -> np.ndarray:
    """(n_faces, 3) number of v, vt, vn records before each face line."""
    n = np.zeros(3, dtype=np.int64)
    out = []
    for ln in lines:
        head = ln[:3]
        if head[:2] == "v ":
            n[0] += 1
        elif head == "vt ":
            n[1] += 1
        elif head == "vn ":
            n[2] += 1
        elif head[:2] == "f " or head == "fo ":
            out.append(n.copy())
    return np.array(out, dtype=np.int64).reshape(-1, 3)


#: Statements that hold for the faces after them, and the face attribute each becomes.
_STATES = {"usemtl": "material", "g": "group", "o": "object", "s": "smoothing"}


def _face_states(lines, present) -> dict:
    """Per state statement (``usemtl``, ``g``, ``o``, ``s``): (ids (n_faces,) int32, labels),
    the value in force at each face line (-1 before the first statement)."""
    ids = {k: [] for k in present}
    labels = {k: {} for k in present}
    cur = {k: -1 for k in present}
    for ln in lines:
        if ln[:2] == "f " or ln[:3] == "fo ":
            for k in present:
                ids[k].append(cur[k])
            continue
        head, _, rest = ln.partition(" ")
        if head in cur:
            value = " ".join(rest.split())
            if head == "s" and value in ("off", "0", ""):
                cur[head] = -1
                continue
            cur[head] = labels[head].setdefault(value, len(labels[head]))
    return {k: (np.asarray(ids[k], dtype=np.int32), tuple(labels[k])) for k in present}


def _materials(lines, resolver, warnings):
    """Materials and images of the file's ``mtllib`` statements, and the files read."""
    materials, images, files = [], [], []
    for ln in lines:
        if ln[:7] != "mtllib ":
            continue
        rest = ln[7:].strip()
        whole = resolver.check(rest, decoded=True)[0] if " " in rest else None
        names = [rest] if whole is not None and whole.is_file() else rest.split()
        for name in names:
            f = resolver.resolve(name, "mtllib", decoded=True)
            if f is None:
                continue                      # refused and skipped (resolver.dropped)
            if not f.is_file():
                warnings.append(f"mtllib {name!r} not found; its materials are names only")
                continue
            files.append(str(f))
            materials.extend(parse_mtl(f.read_bytes(), name, resolver, images, warnings))
    return materials, images, files


def read_obj(path, resolver: Resolver | None = None) -> Asset:
    """Read a Wavefront OBJ file into an :class:`~meshtool.asset.Asset` in file face order.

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
    resolver = resolver or Resolver(path)
    data = read_file_bytes(path)
    warnings: list[str] = []
    text = decode_text(data, path, warnings)
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    if "\\" in text:
        text = text.replace("\\\n", " ")
    if "\t" in text:
        text = text.replace("\t", " ")
    comments = ()
    if "#" in text:
        comments = tuple(("comment", c.strip()) for c in re.findall(r"#([^\n]*)", text)
                         if c.strip())
        text = re.sub(r"#[^\n]*", "", text)
    lines = text.split("\n")
    if text[:1] == " " or "\n " in text:
        lines = [ln.lstrip(" ") for ln in lines]
    v_lines = [ln[2:] for ln in lines if ln[:2] == "v "]
    vt_lines = [ln[3:] for ln in lines if ln[:3] == "vt "]
    vn_lines = [ln[3:] for ln in lines if ln[:3] == "vn "]
    f_payload = [ln[2:] if ln[1] == " " else ln[3:] for ln in lines
                 if ln[:2] == "f " or ln[:3] == "fo "]
    n_other = {k: text.count(f"\n{k} ") + (text[:2] == k + " ") for k in ("l", "p")}
    f_rows = None

    def face_line(i):
        nonlocal f_rows
        if f_rows is None:
            f_rows = [j for j, ln in enumerate(lines) if ln[:2] == "f " or ln[:3] == "fo "]
        return f_rows[i] + 1

    v = _rows(v_lines, "v", path, 3)
    if v is None:
        raise BadFileError("OBJ file has no vertices ('v' lines)", path)
    color = v[:, 3:6] if v.shape[1] >= 6 else None
    v = np.ascontiguousarray(v[:, :3])
    vt = _rows(vt_lines, "vt", path, 1) if vt_lines else None
    if vt is not None and vt.shape[1] == 1:                   # 1-D texture coordinates
        vt = np.column_stack([vt, np.zeros(len(vt))])
    if vt is not None:
        vt = vt[:, :3] if vt.shape[1] >= 3 and bool(np.any(vt[:, 2] != 0)) else vt[:, :2]
    vn = _rows(vn_lines, "vn", path, 3)
    if vn is not None:
        vn = vn[:, :3]
    if not f_payload:
        raise BadFileError(f"OBJ file has no faces ('f' lines; {len(v)} vertices)", path)

    block = "\n".join(f_payload)
    if "  " in block:
        block = re.sub(r" {2,}", " ", block)
    if " \n" in block or "\n " in block or block[:1] == " " or block[-1:] == " ":
        block = re.sub(r" ?\n ?", "\n", block).strip(" ")
    f_lines = block.split("\n")
    counts = np.fromiter((ln.count(" ") + 1 if ln else 0 for ln in f_lines), dtype=np.int64,
                         count=len(f_lines))
    small = np.flatnonzero(counts < 3)
    if len(small):
        raise BadFileError(f"{len(small)} OBJ faces with fewer than 3 corners (first: line "
                           f"{face_line(int(small[0]))})", path)
    raw = _corner_fields(block, counts, path, face_line)
    if bool((raw < 0).any()):          # relative indices: count the records before each face
        base = np.repeat(_records_before(lines), counts, axis=0)
    else:
        base = np.zeros((len(raw), 3), dtype=np.int64)
    cv = _resolve(raw[:, 0], base[:, 0], len(v), "vertex (v)", path, face_line, counts, False)
    ct = _resolve(raw[:, 1], base[:, 1], 0 if vt is None else len(vt), "texture coordinate (vt)",
                  path, face_line, counts, True)
    cn = _resolve(raw[:, 2], base[:, 2], 0 if vn is None else len(vn), "normal (vn)",
                  path, face_line, counts, True)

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
    dropped = []
    if any(n_other.values()):
        warnings.append(f"{n_other['l']} line (l) and {n_other['p']} point (p) elements ignored")
        dropped.append(f"{n_other['l']} line (l) and {n_other['p']} point (p) elements "
                       "(meshtool reads faces)")
    attributes = [Attribute(name, "vertex", a, kind="uv" if name == "texcoord" else "color",
                            note="NaN where a corner names no vt" if name == "texcoord"
                            and bool(np.isnan(a).any()) else "")
                  for name, a in attrs.items()]
    materials, images, files = _materials(lines, resolver, warnings)
    present = [k for k in _STATES if re.search(rf"(?:^|\n){k} ", text)]
    if present:
        states = _face_states(lines, present)
        for k in present:
            ids, labels = states[k]
            if k == "usemtl":
                known = {m.name: i for i, m in enumerate(materials)}
                missing = [n for n in labels if n not in known]
                for n in missing:
                    known[n] = len(materials)
                    materials.append(Material(name=n))
                if missing:
                    warnings.append(f"{len(missing)} usemtl names are not in any mtllib (first: "
                                    f"{missing[0]!r}); kept as names")
                table = np.array([known[n] for n in labels] + [-1], dtype=np.int32)
                attributes.append(Attribute("material", "face", table[ids], kind="material"))
            else:
                attributes.append(Attribute(_STATES[k], "face", ids, kind="label",
                                            labels=labels))
    all_tri = bool(np.all(counts == 3))
    return Asset(vertices=vertices, faces=faces, normals=normals,
                 provenance=Provenance(path=str(path), format="obj", encoding="ascii",
                                       resources=tuple(files)),
                 position_dtype=np.float64, attributes=tuple(attributes),
                 materials=tuple(materials), images=tuple(images), comments=comments,
                 face_records=len(counts), vertex_file_index=vertex_file_index,
                 warnings=warnings, dropped=tuple(dropped) + tuple(resolver.dropped),
                 _face_polygon=None if all_tri else face_polygon)
