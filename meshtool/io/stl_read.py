"""STL reader: binary (numpy, also when the 80-byte header starts with "solid") and ascii
(trimesh's ``load_stl_ascii``, every ``solid ... endsolid`` block in file order).

A file is binary when its size is exactly ``84 + 50 * n`` for the facet count ``n`` in its
header (this is how torus.STL, a binary file whose header starts with "solid", is told from
ascii); otherwise it must be ascii. Facet corners are welded where their positions are
bitwise equal (no tolerance), so normals can be computed across faces; face order and
corner order stay those of the file. STL facet normals are not vertex normals:
``normals`` is None.
"""

from __future__ import annotations

import io
import logging

import numpy as np

from ..asset import Asset, Attribute, Provenance
from ..errors import BadFileError
from ..resolve import read_file_bytes

__all__ = ["read_stl"]

_FACET = np.dtype([("normal", "<f4", (3,)), ("vertices", "<f4", (3, 3)), ("attr", "<u2")])


def read_stl(path, resolver=None) -> Asset:
    """Read a binary or ascii STL file into an :class:`~meshtool.asset.Asset` (welded by
    exact position).

    Facet normals become the face attribute ``facet_normal`` (F, 3) float32 (they are not
    vertex normals); a binary file's 2-byte attribute field the face attribute
    ``attribute`` (uint16, when any is non-zero: VisCAM / SolidView colours); the 80-byte
    header (binary) or the ``solid`` names (ascii), as text, the asset's comments.

    Raises
    ------
    BadFileError
        Neither a binary STL whose size matches its facet count nor a parsable ascii STL.
    """
    data = read_file_bytes(path)
    warnings: list[str] = []
    corners = None
    attributes = []
    comments = ()
    encoding = "binary"
    if len(data) >= 84:
        n = int(np.frombuffer(data, "<u4", 1, 80)[0])
        if len(data) == 84 + 50 * n:
            facets = np.frombuffer(data, _FACET, n, 84)
            corners = facets["vertices"].reshape(-1, 3).astype(np.float64)
            attributes.append(Attribute("facet_normal", "face", facets["normal"],
                                        kind="normal"))
            if bool(np.any(facets["attr"])):
                attributes.append(Attribute("attribute", "face", facets["attr"]))
            head = data[:80].rstrip(b"\0 ").decode("latin-1")
            if head and head.isprintable():
                comments = (("comment", head),)
    if corners is None:
        encoding = "ascii"
        if not data.lstrip()[:5].lower() == b"solid":
            size = "shorter than the 84-byte header" if len(data) < 84 else (
                f"{len(data)} bytes, but its header's {n} facets need {84 + 50 * n}")
            raise BadFileError(f"not a valid STL file: as binary STL it is {size} (truncated or "
                               "corrupt), and it does not start with 'solid' (ascii STL)", path)
        corners, facet_normals, names = _ascii_corners(data, path, warnings)
        if facet_normals is not None:
            attributes.append(Attribute("facet_normal", "face", facet_normals, kind="normal"))
        comments = tuple(("comment", f"solid {n}") for n in names if n)
    if len(corners) == 0:
        raise BadFileError("STL file has no facets", path)
    vertices, faces, first = _weld_exact(corners)
    return Asset(vertices=vertices, faces=faces, normals=None,
                 provenance=Provenance(path=str(path), format="stl", encoding=encoding),
                 position_dtype=np.float32 if encoding == "binary" else np.float64,
                 attributes=tuple(attributes), comments=comments, warnings=warnings,
                 vertex_file_index=first)


def _weld_exact(corners: np.ndarray):
    """Merge corners with bitwise-equal positions (+0.0 and -0.0 are the same), keeping the
    order of first use. Returns vertices (V, 3), faces (F, 3) and the first corner of each."""
    c = corners + 0.0                                   # -0.0 -> +0.0
    bits = c.view(np.uint64).reshape(-1, 3)
    order = np.lexsort((bits[:, 2], bits[:, 1], bits[:, 0]))
    sb = bits[order]
    new = np.ones(len(sb), dtype=bool)
    new[1:] = np.any(sb[1:] != sb[:-1], axis=1)
    group = np.cumsum(new) - 1                          # group id in sorted order
    first_sorted = order[new]                           # lexsort is stable: first corner
    rank = np.argsort(first_sorted, kind="stable")      # groups ordered by first use
    relabel = np.empty(len(rank), dtype=np.int64)
    relabel[rank] = np.arange(len(rank))
    vertex_of_corner = np.empty(len(c), dtype=np.int64)
    vertex_of_corner[order] = relabel[group]
    first = first_sorted[rank].astype(np.int64)
    return np.ascontiguousarray(c[first]), vertex_of_corner.reshape(-1, 3), first


def _ascii_corners(data: bytes, path, warnings) -> np.ndarray:
    import warnings as _w

    from trimesh.exchange.stl import load_stl_ascii

    if b"endsolid" not in data.lower():
        raise BadFileError("ascii STL has no 'endsolid' line (truncated)", path)
    log = logging.getLogger("trimesh")
    level = log.level
    log.setLevel(logging.CRITICAL)          # it logs a traceback for unparsable facet normals
    try:
        with _w.catch_warnings():
            _w.simplefilter("error")        # numpy's "could not be read to its end"
            got = load_stl_ascii(io.BytesIO(data))
    except (ValueError, DeprecationWarning, UnicodeDecodeError) as err:
        raise BadFileError(f"ascii STL could not be parsed ({err})", path) from err
    finally:
        log.setLevel(level)
    solids = list(got["geometry"].values()) if "geometry" in got else [got]
    if len(solids) > 1:
        warnings.append(f"{len(solids)} solid blocks concatenated in file order")
    parts = [np.asarray(s["vertices"], dtype=np.float64).reshape(-1, 3) for s in solids]
    n_facet = data.lower().count(b"endfacet")
    corners = np.concatenate(parts) if parts else np.zeros((0, 3))
    if 3 * n_facet != len(corners):
        raise BadFileError(f"ascii STL has {n_facet} facets but {len(corners)} vertex lines "
                           "(need 3 per facet)", path)
    normals = [np.asarray(s.get("face_normals"), dtype=np.float64).reshape(-1, 3)
               if s.get("face_normals") is not None else None for s in solids]
    fn = np.concatenate(normals) if normals and all(n is not None for n in normals) else None
    if fn is not None and len(fn) != n_facet:
        fn = None
    names = [str((s.get("metadata") or {}).get("name", "") or "") for s in solids]
    return corners, fn, names
