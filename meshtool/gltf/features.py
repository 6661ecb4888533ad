"""The ``features`` layout's glTF pieces: the flag as an EXT_mesh_features feature ID, eta and
the bound as EXT_structural_metadata property attributes (docs/schema.md).

Both extensions are Cesium vendor extensions with the status *Draft* (CesiumGS/glTF,
``extensions/2.0/Vendor/EXT_mesh_features`` and ``EXT_structural_metadata``); both are
optional (``extensionsUsed``, never ``extensionsRequired``), so a reader without them still
draws the mesh.

* ``_FEATURE_ID_n`` (FLOAT SCALAR, integer values; n is 0 unless the input already has
  feature-ID attributes): 1 = normalize, 0 = may skip, equal on the three corners of every
  face. The primitive's ``EXT_mesh_features.featureIds`` entry says so: ``featureCount`` 2,
  ``label`` :data:`LABEL`, ``attribute`` n.
* with classes (a bake with ``tiers``, issue 16) a second set, labelled
  :data:`TIER_LABEL`, on the next free ``_FEATURE_ID_m``: the class index (0 = the
  cheapest method), ``featureCount`` = the number of classes; the method names, in class
  order, are the primitive's ``extras.meshtool.tiers`` (and the bake parameters' ``tiers``).
  The 0/1 set stays, for readers that know only the flag; vertices are split where the
  classes differ.
* ``_ETA`` and ``_BOUND`` (FLOAT32 SCALAR): per vertex the largest value among the faces
  that use the vertex (vertices are shared by faces of one flag only), so the smallest of a
  face's three corner values is an upper bound of the face's own; +inf is stored as the
  float32 maximum. Declared as the property attribute of class :data:`CLASS` in the root's
  ``EXT_structural_metadata`` schema.
"""

from __future__ import annotations

import re

import numpy as np

from .accessors import ARRAY_BUFFER, FLT_MAX, primitive_triangles, read_accessor

__all__ = ["LABEL", "TIER_LABEL", "CLASS", "tier_attribute", "SCHEMA_ID", "MESH_FEATURES", "STRUCTURAL_METADATA",
           "PROPERTY_ATTRIBUTES", "vertex_max", "declare_metadata", "feature_attribute_name",
           "feature_accessors", "strip_features", "mark_primitive", "feature_set",
           "flag_attribute", "face_flags"]

MESH_FEATURES = "EXT_mesh_features"
STRUCTURAL_METADATA = "EXT_structural_metadata"
#: The label of meshtool's feature-ID set (labels must match ``^[a-zA-Z_][a-zA-Z0-9_]*$``).
LABEL = "meshtool_normalize"
#: The label of the feature-ID set of the classes (:func:`tier_attribute`).
TIER_LABEL = "meshtool_tier"
#: The metadata class of the property attributes, and the id of the schema meshtool writes.
CLASS = "meshtool_face"
SCHEMA_ID = "meshtool"
#: property id -> vertex attribute
PROPERTY_ATTRIBUTES = {"eta": "_ETA", "bound": "_BOUND"}
_CLASS_DEF = {
    "name": "meshtool face criteria",
    "description": "Adaptive normal normalization (Romanyuk & Obidnyk 2012): per vertex the "
                   "largest value among the faces that use it; the smallest of a face's "
                   "corner values bounds the face's own. 3.4028235e38 stands for undefined.",
    "properties": {
        "eta": {"description": "eta, the paper's error estimate of skipping renormalization",
                "type": "SCALAR", "componentType": "FLOAT32", "required": True},
        "bound": {"description": "the exact bound of the skip error (threshold test)",
                  "type": "SCALAR", "componentType": "FLOAT32", "required": True},
    },
}
_FEATURE_RE = re.compile(r"_FEATURE_ID_(0|[1-9][0-9]*)$")


def vertex_max(faces, face_values, n_vertices: int) -> np.ndarray:
    """(V,) float32: per vertex the largest of ``face_values`` over the faces that use it
    (0 for unused vertices); +inf and values beyond float32 become the float32 maximum.

    Parameters
    ----------
    faces : (F, 3) int
    face_values : (F,) float
    n_vertices : int
    """
    v = np.minimum(np.nan_to_num(np.asarray(face_values, dtype=np.float64), nan=np.inf),
                   FLT_MAX)
    out = np.zeros(n_vertices, dtype=np.float64)
    np.maximum.at(out, np.asarray(faces, dtype=np.int64).reshape(-1), np.repeat(v, 3))
    return out.astype(np.float32)


def feature_attribute_name(attributes: dict) -> str:
    """``_FEATURE_ID_n`` for meshtool's set: the first n the primitive's ``attributes`` (other
    than meshtool's own) do not use, 0 for a primitive without feature IDs."""
    n = 0
    while f"_FEATURE_ID_{n}" in attributes:
        n += 1
    return f"_FEATURE_ID_{n}"


def declare_metadata(doc: dict) -> int | None:
    """Add meshtool's class and property attribute to the document's EXT_structural_metadata
    (created if absent; an existing schema keeps its classes) and both extensions to
    ``extensionsUsed``; the property attribute's index. None when the document's schema is
    external (``schemaUri``): a class cannot be added to it."""
    used = doc.setdefault("extensionsUsed", [])
    for name in (MESH_FEATURES, STRUCTURAL_METADATA):
        if name not in used:
            used.append(name)
    ext = doc.setdefault("extensions", {}).setdefault(STRUCTURAL_METADATA, {})
    if "schemaUri" in ext:
        return None
    schema = ext.setdefault("schema", {"id": SCHEMA_ID})
    schema.setdefault("classes", {})[CLASS] = _CLASS_DEF
    pas = ext.setdefault("propertyAttributes", [])
    for i, pa in enumerate(pas):
        if isinstance(pa, dict) and pa.get("class") == CLASS:
            return i
    pas.append({"class": CLASS, "properties": {k: {"attribute": a} for k, a in
                                                PROPERTY_ATTRIBUTES.items()}})
    return len(pas) - 1


def feature_accessors(out, faces, normalize, face_eta, face_bound, n_vertices: int,
                      tier=None) -> dict:
    """The accessors of the feature IDs and of ``_ETA`` / ``_BOUND`` for vertices shared by
    faces of one flag (and class) only: ``{"ids": i, "_ETA": j, "_BOUND": k}``, with
    ``"tier_ids"`` when ``tier`` ((F,) class indices) is given.

    Parameters
    ----------
    out : BufferBuilder
    faces : (F, 3) int
        Triangles into the ``n_vertices`` vertices.
    normalize : (F,) bool
    face_eta, face_bound : (F,) float
    """
    faces = np.asarray(faces, dtype=np.int64)
    # FLOAT, which the spec allows for feature IDs: the same 4 bytes a padded UNSIGNED_BYTE
    # takes, and Blender 5.0's importer fails on an UNSIGNED_BYTE custom attribute
    ids = np.zeros(n_vertices, dtype=np.float32)
    ids[faces.reshape(-1)] = np.repeat(np.asarray(normalize, dtype=np.float32), 3)
    acc = {"ids": out.accessor(ids.reshape(-1, 1), "SCALAR", target=ARRAY_BUFFER),
           "_ETA": out.accessor(vertex_max(faces, face_eta, n_vertices), "SCALAR",
                                target=ARRAY_BUFFER),
           "_BOUND": out.accessor(vertex_max(faces, face_bound, n_vertices), "SCALAR",
                                  target=ARRAY_BUFFER)}
    if tier is not None:
        tids = np.zeros(n_vertices, dtype=np.float32)
        tids[faces.reshape(-1)] = np.repeat(np.asarray(tier, dtype=np.float32), 3)
        acc["tier_ids"] = out.accessor(tids.reshape(-1, 1), "SCALAR", target=ARRAY_BUFFER)
    return acc


def strip_features(prim: dict) -> dict:
    """Remove meshtool's feature IDs, ``_ETA`` and ``_BOUND`` (an earlier bake's) from a
    primitive's attributes, in place; the primitive."""
    attrs = prim.get("attributes") if isinstance(prim.get("attributes"), dict) else {}
    for mine in (tier_attribute(prim), flag_attribute(prim)):
        if mine is not None:
            attrs.pop(mine, None)
    for key in PROPERTY_ATTRIBUTES.values():
        attrs.pop(key, None)
    return prim


def mark_primitive(prim: dict, accessors: dict, property_attribute: int | None,
                   n_tiers: int = 0) -> dict:
    """Give a primitive (already :func:`strip_features`-ed) meshtool's feature-ID attribute,
    ``_ETA``, ``_BOUND`` (``accessors`` of :func:`feature_accessors`) and its two extension
    objects, in place (other feature-ID sets and property attributes are kept); with
    ``accessors["tier_ids"]`` the classes' set too (``featureCount`` ``n_tiers``); the
    primitive."""
    attrs = prim["attributes"]
    name = feature_attribute_name(attrs)
    attrs[name] = accessors["ids"]
    tier_name = None
    if "tier_ids" in accessors:
        tier_name = feature_attribute_name(attrs)
        attrs[tier_name] = accessors["tier_ids"]
    for key in PROPERTY_ATTRIBUTES.values():
        attrs[key] = accessors[key]
    if not isinstance(prim.get("extensions"), dict):
        prim["extensions"] = {}
    ext = prim["extensions"]
    mf = ext.get(MESH_FEATURES) if isinstance(ext.get(MESH_FEATURES), dict) else {}
    sets = [f for f in mf.get("featureIds") or [] if isinstance(f, dict)
            and f.get("label") not in (LABEL, TIER_LABEL)]
    sets.append({"featureCount": 2, "attribute": int(name.rsplit("_", 1)[1]), "label": LABEL})
    if tier_name is not None:
        sets.append({"featureCount": int(n_tiers), "attribute": int(tier_name.rsplit("_", 1)[1]),
                     "label": TIER_LABEL})
    ext[MESH_FEATURES] = {**mf, "featureIds": sets}
    if property_attribute is not None:
        sm = ext.get(STRUCTURAL_METADATA) if isinstance(ext.get(STRUCTURAL_METADATA),
                                                        dict) else {}
        pas = [i for i in sm.get("propertyAttributes") or [] if i != property_attribute]
        ext[STRUCTURAL_METADATA] = {**sm, "propertyAttributes": pas + [property_attribute]}
    return prim


def feature_set(prim: dict, label: str = LABEL) -> dict | None:
    """The primitive's ``featureIds`` entry labelled ``label`` (default :data:`LABEL`) with
    an attribute, or None."""
    for f in _feature_ids(prim):
        if f.get("label") == label and isinstance(f.get("attribute"), int):
            return f
    return None


def tier_attribute(prim: dict) -> str | None:
    """The vertex attribute of the classes' feature-ID set (:data:`TIER_LABEL`), or None."""
    attrs = prim.get("attributes") if isinstance(prim.get("attributes"), dict) else {}
    fs = feature_set(prim, TIER_LABEL)
    if fs is None:
        return None
    name = f"_FEATURE_ID_{fs['attribute']}"
    return name if name in attrs else None


def flag_attribute(prim: dict) -> str | None:
    """The vertex attribute holding meshtool's flags, or None: the attribute of the set
    labelled :data:`LABEL`; else ``_FEATURE_ID_0`` unless a set with another label claims it
    (optimizers such as gltfpack keep the attribute but drop the extension object and the
    extras, so an undeclared ``_FEATURE_ID_0`` counts as meshtool's, as ``meshtool verify``
    reads it)."""
    attrs = prim.get("attributes") if isinstance(prim.get("attributes"), dict) else {}
    fs = feature_set(prim)
    if fs is not None:
        name = f"_FEATURE_ID_{fs['attribute']}"
        return name if name in attrs else None
    if "_FEATURE_ID_0" not in attrs:
        return None
    for f in _feature_ids(prim):
        if f.get("attribute") == 0 and isinstance(f.get("label"), str):
            return None
    return "_FEATURE_ID_0"


def _feature_ids(prim: dict) -> list:
    ext = prim.get("extensions") if isinstance(prim.get("extensions"), dict) else {}
    mf = ext.get(MESH_FEATURES) if isinstance(ext.get(MESH_FEATURES), dict) else {}
    ids = mf.get("featureIds")
    return [f for f in ids if isinstance(f, dict)] if isinstance(ids, list) else []


def face_flags(doc, prim: dict) -> np.ndarray | None:
    """Per-face ``normalize`` of a primitive with meshtool's feature IDs
    (:func:`flag_attribute`), (T,) bool in the primitive's triangle order, or None.

    A face is normalize = 1 unless all three corners hold feature ID 0 (the safe side for
    corners that disagree, e.g. after a tool welded vertices across the flags).
    """
    name = flag_attribute(prim)
    if name is None:
        return None
    acc = prim["attributes"][name]
    ids = np.asarray(read_accessor(doc, acc), dtype=np.float64).reshape(-1)
    tris = primitive_triangles(doc, prim)
    return ~(ids[tris] == 0).all(axis=1)
