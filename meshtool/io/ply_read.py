"""PLY reader: every element, property and comment of the file into an :class:`~meshtool.asset.Asset`.

The elements are read by :mod:`meshtool.io.ply_elements` (numpy; ascii and binary, lists of
any type). Here they become the asset:

* ``vertex``: ``x y z`` the positions (their stored type kept), ``nx ny nz`` (or
  ``normal_x ...``) the authored normals; every other property an attribute of the vertex
  domain under its own name and type (``red``, ``s``, ``quality`` ...), list properties too;
* ``face``: ``vertex_indices`` (or ``vertex_index``, or the element's only list) the polygons,
  triangulated in place; every other property a face attribute per polygon record, except
  per-wedge lists (``texcoord`` with two floats per corner, as MeshLab writes them), which
  become corner attributes (F, 3, 2) of the triangles;
* other elements are kept bit-exact (:class:`~meshtool.asset.Element`);
* ``comment`` and ``obj_info`` lines are kept in order; ``comment TextureFile NAME`` (MeshLab)
  also becomes an image and a material, resolved inside the asset's folder
  (:mod:`meshtool.resolve`).
"""

from __future__ import annotations

import numpy as np

from ..asset import Asset, Attribute, Element, Image, Material, Provenance, TextureRef
from ..errors import BadFileError
from ..resolve import Resolver, read_file_view
from ..kernels.threads import cast, fill_rows
from ..kernels.geometry import index_dtype as _index_dtype
from .ply_elements import _binary_one_list, _binary_walk, _Element, _Prop  # noqa: F401
from .ply_elements import parse_header, read_elements
from .polygons import validated_triangles

__all__ = ["read_ply", "WEDGE_UV_NAMES"]

_NORMAL_NAMES = (("nx", "ny", "nz"), ("normal_x", "normal_y", "normal_z"))
#: Face list properties read as per-corner UVs when they hold 2 values per corner.
WEDGE_UV_NAMES = ("texcoord", "texcoords", "wedge_texcoord", "wedge_tex_coord")
_COLOR = {"red", "green", "blue", "alpha", "r", "g", "b", "a", "diffuse_red", "diffuse_green",
          "diffuse_blue", "diffuse_alpha"}
_UV = {"s", "t", "u", "v", "texture_u", "texture_v", "texture_s", "texture_t"}


def _kind(name: str) -> str:
    n = name.lower()
    if n in _COLOR:
        return "color"
    if n in _UV:
        return "uv"
    if n in ("material_index", "texnumber"):
        return "material" if n == "texnumber" else "scalar"
    return "scalar"


def _list_values(counts, values, count):
    """(counts int64 or None, values): (count, k) when every list has k entries, else flat."""
    counts = np.asarray(counts)
    if count == 0:
        return None, np.asarray(values).reshape(0, 0)
    k = int(counts[0])
    if bool(np.all(counts == k)):
        return None, np.asarray(values).reshape(count, k)
    return np.ascontiguousarray(counts, dtype=np.int64), np.asarray(values).reshape(-1)


def read_ply(path, resolver: Resolver | None = None) -> Asset:
    """Read a PLY file (any encoding) into an :class:`~meshtool.asset.Asset` in file face order.

    Raises
    ------
    BadFileError
        Not PLY, bad header, data shorter than the header's counts, no vertex/face element,
        a face with fewer than 3 corners, an index outside ``[0, V)``, a ``TextureFile``
        outside the asset folder (unless the resolver skips such references).
    """
    p = str(path)
    resolver = resolver or Resolver(p)
    data = read_file_view(p)
    warnings: list[str] = []
    header = parse_header(data, p, warnings)
    els = read_elements(data, header, p, warnings)
    by_name = {el.name: el for el in header.elements}
    vert = els.get("vertex")
    if vert is None:
        raise BadFileError("PLY file has no 'vertex' element", p)
    for c in "xyz":
        if c not in vert or isinstance(vert[c], tuple):
            raise BadFileError(f"PLY vertex element has no scalar property {c!r}", p)
    vertices = _columns(vert, "xyz")
    pdt = {np.dtype(vert[c].dtype).newbyteorder("=") for c in "xyz"}
    position_dtype = pdt.pop() if len(pdt) == 1 else np.dtype(np.float64)
    normals = None
    used = {"x", "y", "z"}
    for names in _NORMAL_NAMES:
        if all(n in vert and not isinstance(vert[n], tuple) for n in names):
            normals = _columns(vert, names)
            used.update(names)
            break
    attributes = []
    for prop in by_name["vertex"].props:
        if prop.name in used:
            continue
        v = vert[prop.name]
        if isinstance(v, tuple):
            counts, values = _list_values(v[0], v[1], len(vertices))
            attributes.append(Attribute(prop.name, "vertex", values, kind="list", counts=counts,
                                        count_dtype=prop.count_dtype))
        else:
            attributes.append(Attribute(prop.name, "vertex", v, kind=_kind(prop.name)))

    face = els.get("face")
    if face is None:
        raise BadFileError(f"PLY file has no 'face' element ({len(vertices)} vertices only)", p)
    face_el = by_name["face"]
    lists = [q.name for q in face_el.props if q.count_dtype]
    key = next((k for k in ("vertex_indices", "vertex_index") if k in lists),
               lists[0] if len(lists) == 1 else None)
    if key is None:
        raise BadFileError("PLY face element has no 'vertex_indices' list property", p)
    counts, flat = face[key]
    flat = np.asarray(flat)                # one copy, from a view of the file
    flat = cast(flat, _index_dtype(flat)).reshape(-1)
    n_rec = face_el.count
    wedge = [q for q in face_el.props if q.count_dtype and q.name != key
             and q.name.lower() in WEDGE_UV_NAMES
             and len(np.asarray(face[q.name][1]).reshape(-1)) == 2 * len(flat)
             and bool(np.all(np.asarray(face[q.name][0]) == 2 * np.asarray(counts)))]
    all_tri = bool(np.all(np.asarray(counts) == 3))
    corner_ids = None
    if wedge and not all_tri:
        faces, face_polygon, corner_ids = validated_triangles(vertices, counts, flat, p,
                                                              "PLY face", corners=True)
    else:
        faces, face_polygon = validated_triangles(vertices, counts, flat, p, "PLY face",
                                                  polygon_ids=not all_tri)
    for base in (faces, flat):      # the faces and their memory: read-only (index_range)
        while isinstance(base, np.ndarray):
            base.setflags(write=False)
            base = base.base
    index_dtype = face_el.props[[q.name for q in face_el.props].index(key)]
    for prop in face_el.props:
        if prop.name == key:
            continue
        v = face[prop.name]
        if not isinstance(v, tuple):
            attributes.append(Attribute(prop.name, "face", v, kind=_kind(prop.name)))
            continue
        if prop in wedge:
            uv = np.asarray(v[1]).reshape(-1, 2)
            per_corner = uv[corner_ids] if corner_ids is not None else uv.reshape(-1, 3, 2)
            attributes.append(Attribute(prop.name, "corner", per_corner, kind="uv",
                                        count_dtype=prop.count_dtype))
            continue
        counts_p, values = _list_values(v[0], v[1], n_rec)
        attributes.append(Attribute(prop.name, "face", values, kind="list", counts=counts_p,
                                    count_dtype=prop.count_dtype))

    elements = []
    prev = ""
    for el in header.elements:
        if el.name not in ("vertex", "face"):
            elements.append(Element(el.name, el.count, tuple((q.name, q.dtype, q.count_dtype)
                                                             for q in el.props),
                                    els[el.name], after=prev))
        prev = el.name
    images, materials, comments = _texture_files(header.comments, resolver)
    return Asset(vertices=vertices, faces=faces, normals=normals,
                 provenance=Provenance(path=p, format="ply", encoding=header.format,
                                       info={"face_list": (index_dtype.count_dtype,
                                                           index_dtype.dtype),
                                             "face_list_name": key,
                                             "element_order": [el.name for el in
                                                               header.elements]}),
                 position_dtype=position_dtype, attributes=tuple(attributes),
                 materials=materials, images=images, comments=comments,
                 elements=tuple(elements), face_records=n_rec, warnings=warnings,
                 dropped=tuple(resolver.dropped),
                 _face_polygon=None if all_tri else face_polygon)


def _columns(element: dict, names) -> np.ndarray:
    """(n, k) float64 of scalar properties, converted straight into place (no per-column
    float64 copies to stack)."""
    out = np.empty((len(element[names[0]]), len(names)), dtype=np.float64)

    def work(lo, hi):
        for j, name in enumerate(names):
            out[lo:hi, j] = element[name][lo:hi]

    fill_rows(work, len(out))         # the new rows filled on the kernel threads
    return out


def _texture_files(comments, resolver):
    """Images and materials of ``comment TextureFile NAME`` lines (MeshLab's convention: the
    face property ``texnumber`` picks one); refused references are left out of the comments."""
    images, materials, kept = [], [], []
    for kw, text in comments:
        if kw == "comment" and text.split(" ", 1)[0] == "TextureFile":
            name = text.split(" ", 1)[1].strip() if " " in text else ""
            f = resolver.resolve(name, "TextureFile", decoded=True) if name else None
            if f is None and name:
                continue                          # skipped: listed in resolver.dropped
            images.append(Image(name=name, path=f))
            stem = name.rsplit("/", 1)[-1].rsplit(".", 1)[0]
            materials.append(Material(name=stem or f"texture{len(images) - 1}",
                                      base_color=(1.0, 1.0, 1.0, 1.0),
                                      textures={"base_color": TextureRef(len(images) - 1)}))
        kept.append((kw, text))
    return tuple(images), tuple(materials), tuple(kept)
