"""An :class:`~meshtool.asset.Asset` plus the bake's per-face arrays -> a PLY file.

Everything PLY can hold is written (docs/schema.md has the table):

* vertex ``x y z`` in the stored type (glTF world expansion: float32; text formats: double),
  ``nx ny nz`` float32 (the normals the flags were computed from), then every vertex
  attribute: a PLY input's properties under their names and types, bit-exact; UV sets as
  ``s t`` (``sN tN`` for set N > 0; glTF's V flipped to PLY's bottom-left origin), colours as
  ``red green blue [alpha]`` (their type), tangents ``tx ty tz tw``, other k-wide arrays
  ``NAME_0 .. NAME_k-1``;
* face ``vertex_indices`` (the input's count and index types where they still fit), every face
  property of a PLY input (lists included, types kept), its per-wedge lists per triangle
  corner, the face data of other formats as float (OBJ ``material group object smoothing``
  ids, STL ``facet_nx facet_ny facet_nz``, OFF face colours, glTF ``material``), then the
  flags (``eta bound normalize quality [highlight]``, float32);
* the input's other elements, bit-exact, in their place; its comments and ``obj_info`` lines;
  ``comment TextureFile NAME`` for every base-colour texture, the image copied next to the
  output; the bake record, with the material table and the names behind label ids.

What PLY cannot hold is returned, one line each, as ``dropped``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..asset import Asset, index_range
from .companions import companion_name, image_name, write_companions
from .ply_write import Blockwise, PlyElement, PlyProperty, write_elements

__all__ = ["WriteReport", "write_asset_ply", "FLAG_NAMES", "vertex_property_names"]

#: meshtool's own face properties (a PLY input's properties of these names are renamed
#: ``input_NAME``, unless the input is itself a meshtool output: then they are its old flags).
FLAG_NAMES = ("eta", "bound", "normalize", "quality", "highlight")
_RESERVED_VERTEX = {"x", "y", "z", "nx", "ny", "nz"}


@dataclass(frozen=True)
class WriteReport:
    """What a writer wrote: ``files`` ((path, size), ... main file first), ``dropped``
    (what the format could not hold, one line each), ``warnings``."""

    files: tuple = ()
    dropped: tuple = ()
    warnings: tuple = ()


def _uv_index(name: str) -> int:
    tail = name.rsplit("_", 1)[-1]
    return int(tail) if tail.isdigit() else 0


def vertex_property_names(attr, fmt: str) -> tuple | None:
    """The PLY names of a non-PLY vertex attribute's columns (None: written as one list)."""
    v = attr.values
    k = 1 if v.ndim == 1 else v.shape[1]
    if attr.kind == "uv":
        n = _uv_index(attr.name) if fmt in ("gltf", "glb") else 0
        suffix = "" if n == 0 else str(n)
        return (f"s{suffix}", f"t{suffix}", f"w{suffix}")[:k]
    if attr.kind == "color" and k in (3, 4):
        n = _uv_index(attr.name) if fmt in ("gltf", "glb") else 0
        suffix = "" if n == 0 else str(n)
        return tuple(f"{c}{suffix}" for c in ("red", "green", "blue", "alpha")[:k])
    if attr.kind == "tangent" and k == 4:
        return ("tx", "ty", "tz", "tw")
    if k == 1:
        return (attr.name,)
    return tuple(f"{attr.name}_{i}" for i in range(k))


def _valid_name(name: str) -> bool:
    return bool(name) and name.isascii() and all(c.isalnum() or c in "_-." for c in name)


def _vertex_props(asset: Asset, rows, dropped) -> list:
    out = []
    fmt = asset.format
    taken = set(_RESERVED_VERTEX)
    for a in asset.by_domain("vertex"):
        v = np.asarray(a.values)
        if fmt == "ply":
            names = (a.name,)
        else:
            names = vertex_property_names(a, fmt)
        if any(n in taken or not _valid_name(n) for n in names):
            dropped.append(f"vertex attribute {a.name!r} (its PLY name clashes or is not "
                           "ASCII)")
            continue
        taken.update(names)
        if a.kind == "uv" and fmt in ("gltf", "glb") and v.ndim == 2 and v.shape[1] >= 2:
            v = v.copy()
            v[:, 1] = 1 - v[:, 1]               # glTF's top-left origin -> PLY / OpenGL's
        if rows is not None:
            v = v[rows] if a.counts is None else v
        if a.counts is not None:                 # ragged vertex lists
            if rows is not None:
                counts, v = _ragged_rows(a.counts, v, rows)
            else:
                counts = a.counts
            out.append(PlyProperty(names, v, v.dtype, np.dtype(a.count_dtype), counts))
        elif a.is_list():
            out.append(PlyProperty(names, v, v.dtype, np.dtype(a.count_dtype)))
        else:
            out.append(PlyProperty(names, v, v.dtype))
    return out


def _ragged_rows(counts, flat, rows):
    counts = np.asarray(counts, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    c = counts[rows]
    idx = np.repeat(starts[rows], c) + (np.arange(int(c.sum())) - np.repeat(np.cumsum(c) - c, c))
    return c, np.asarray(flat)[idx]


def _face_props(asset: Asset, face_rows, corner_order, dropped, warnings) -> list:
    """The input's face and corner attributes per output face."""
    out = []
    fmt = asset.format
    rebake = _is_meshtool_output(asset)
    records = None
    if asset.triangles_are_records():
        records = face_rows
    else:
        fp = asset.face_polygon
        records = fp if face_rows is None else fp[face_rows]
    for a in asset.attributes:
        if a.domain == "vertex":
            continue
        name = a.name
        if fmt == "ply" and name in FLAG_NAMES:
            if rebake:
                warnings.append(f"face property {name!r} of the input (its earlier bake) "
                                "replaced by this bake's")
                continue
            name = f"input_{name}"
            warnings.append(f"face property {a.name!r} of the input written as {name!r}")
        v = np.asarray(a.values)
        if a.domain == "corner":
            if face_rows is not None:
                v = v[face_rows]
            if corner_order is not None:
                v = np.take_along_axis(v, corner_order[:, :, None], axis=1)
            k = v.shape[2] if v.ndim == 3 else 1
            out.append(PlyProperty((name,), v.reshape(len(v), 3 * k), v.dtype,
                                   np.dtype(a.count_dtype or "u1")))
            continue
        if fmt == "ply":
            if a.counts is not None:
                counts, flat = (a.counts, v) if records is None else \
                    _ragged_rows(a.counts, v, records)
                out.append(PlyProperty((name,), flat, v.dtype, np.dtype(a.count_dtype), counts))
            elif a.is_list():
                out.append(PlyProperty((name,), v if records is None else v[records], v.dtype,
                                       np.dtype(a.count_dtype)))
            else:
                out.append(PlyProperty((name,), v if records is None else v[records], v.dtype))
            continue
        # other formats' face data: float (one type with the flags, for libigl)
        if a.counts is not None or a.is_list():
            dropped.append(f"face list attribute {a.name!r}")
            continue
        k = 1 if v.ndim == 1 else v.shape[1]
        if a.kind == "normal" and k == 3:
            names = (f"{name}_x", f"{name}_y", f"{name}_z") if name != "facet_normal" else \
                ("facet_nx", "facet_ny", "facet_nz")
        elif a.kind == "color" and k in (3, 4):
            names = ("red", "green", "blue", "alpha")[:k]
        else:
            names = (name,) if k == 1 else tuple(f"{name}_{i}" for i in range(k))
        vals = v if records is None else v[records]
        out.append(PlyProperty(names, vals, np.dtype("<f4")))
    return out


def _is_meshtool_output(asset: Asset) -> bool:
    return any(kw == "comment" and text.startswith("meshtool ") for kw, text in asset.comments)


def write_asset_ply(path, asset: Asset, *, vertices, vertex_normals32, faces, face_columns,
                    vertex_rows=None, face_rows=None, corner_order=None, record=None,
                    face_dtypes=None) -> WriteReport:
    """Write an asset with the bake's per-face arrays as binary PLY, atomically.

    Parameters
    ----------
    path : path
    asset : Asset
        Everything else the output carries (attributes, comments, elements, materials).
    vertices : (N, 3) float
        Output positions (the asset's, or split / world-expanded ones).
    vertex_normals32 : (N, 3) float32
    faces : (M, 3) int
        Output triangles.
    face_columns : dict[str, (M,) array]
        The bake's face properties in order (written as float32 unless ``face_dtypes``
        names another type).
    vertex_rows : (N,) int64, optional
        The asset vertex of each output vertex (split or expanded); None: the same vertices.
    face_rows : (M,) int64, optional
        The asset triangle of each output face; None: the same faces.
    corner_order : (M, 3) int64, optional
        Per output face, the asset corner of each of its corners (a mirrored instance swaps 1
        and 2); None: 0 1 2.
    record : dict, optional
        The bake record (a ``materials`` table and ``labels`` are added).
    face_dtypes : dict[str, numpy dtype], optional
        The type of a face column other than float32 (the class ``tier``: uchar).

    Returns
    -------
    WriteReport
    """
    path = Path(path)
    dropped: list = []
    warnings: list = []
    vertices = np.asarray(vertices)
    faces = np.asarray(faces)
    pos_dt = np.dtype(asset.position_dtype).newbyteorder("<")
    vprops = [PlyProperty(("x", "y", "z"), vertices, pos_dt),
              PlyProperty(("nx", "ny", "nz"), vertex_normals32, np.dtype("<f4"))]
    vprops += _vertex_props(asset, vertex_rows, dropped)
    ct, it = (asset.provenance.info.get("face_list") or ("u1", "i4"))
    it = np.dtype(it)
    if len(faces) and (it.kind not in "iu" or index_range(faces)[1] > np.iinfo(it).max):
        it = np.dtype("<i4")
    fprops = [PlyProperty(("vertex_indices",), faces, it.newbyteorder("<"), np.dtype(ct))]
    fprops += _face_props(asset, face_rows, corner_order, dropped, warnings)
    taken = {n for p in fprops for n in p.names}
    for name, arr in face_columns.items():
        if name in taken:               # a renamed input property cannot clash; ours win
            continue
        dt = np.dtype((face_dtypes or {}).get(name, "f4")).newbyteorder("<")
        fprops.append(PlyProperty((name,), arr if isinstance(arr, Blockwise) else
                                  np.asarray(arr), dt))
    elements = {"vertex": PlyElement("vertex", len(vertices), tuple(vprops)),
                "face": PlyElement("face", len(faces), tuple(fprops))}
    for el in asset.elements:
        props = []
        for name, dtype, count_dtype in el.properties:
            v = el.data[name]
            if isinstance(v, tuple):
                counts, vals = np.asarray(v[0]), np.asarray(v[1])
                if vals.ndim == 2 or (len(counts) and bool(np.all(counts == counts[0]))):
                    k = int(counts[0]) if len(counts) else 0
                    props.append(PlyProperty((name,), vals.reshape(el.count, k),
                                             np.dtype(dtype), np.dtype(count_dtype)))
                else:
                    props.append(PlyProperty((name,), vals.reshape(-1), np.dtype(dtype),
                                             np.dtype(count_dtype), counts))
            else:
                props.append(PlyProperty((name,), np.asarray(v), np.dtype(dtype)))
        elements[el.name] = PlyElement(el.name, el.count, tuple(props))
    order = list(asset.provenance.info.get("element_order") or ["vertex", "face"])
    order += [n for n in elements if n not in order]
    comments = [(kw, text) for kw, text in asset.comments
                if not (kw == "comment" and (text.startswith("meshtool ")
                                             or text.split(" ", 1)[0] == "TextureFile"))]
    texture_files, companions, mats = _textures(asset, path.stem, dropped, warnings)
    comments += [("comment", f"TextureFile {name}") for name in texture_files]
    record = dict(record or {})
    if mats:
        record["materials"] = mats
    labels = {a.name: list(a.labels) for a in asset.attributes if a.labels}
    if labels:
        record["labels"] = labels
    size = write_elements(path, [elements[n] for n in order if n in elements],
                          comments=comments, record=record or None)
    files = [(str(path), size)] + write_companions(companions, path.parent)
    return WriteReport(files=tuple(files), dropped=tuple(dropped), warnings=tuple(warnings))


_SLOT_NAMES = {"metallic_roughness": "metallic-roughness", "base_color": "base colour"}


def _textures(asset: Asset, stem: str, dropped, warnings):
    """TextureFile names (one per base-colour image), the companions to write, and the
    material table of the record."""
    names, companions, mats = [], [], []
    taken: dict = {}
    index_of: dict = {}
    for m in asset.materials:
        entry = {"name": m.name, "base_color": list(m.base_color), "metallic": m.metallic,
                 "roughness": m.roughness, "emissive": list(m.emissive), "texture": None}
        for slot, ref in m.textures.items():
            if slot != "base_color":
                dropped.append(f"material {m.name!r} {_SLOT_NAMES.get(slot, slot)} texture "
                               "(PLY holds base-colour textures only, as TextureFile)")
                continue
            if ref.image not in index_of:
                img = asset.images[ref.image] if 0 <= ref.image < len(asset.images) else None
                data = img.read() if img is not None else None
                name = image_name(img, stem, taken, data) if img is not None else \
                    companion_name("texture", taken, data)
                if data is None:
                    warnings.append(f"texture {name!r} of material {m.name!r} is missing; the "
                                    "output refers to it as well")
                else:
                    companions.append((name, data))
                index_of[ref.image] = len(names)
                names.append(name)
            entry["texture"] = index_of[ref.image]
            if ref.transform is not None:
                entry["texture_transform"] = [list(r) for r in ref.transform]
        mats.append(entry)
    return names, companions, mats
