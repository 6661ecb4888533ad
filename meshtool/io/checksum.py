"""The geometry checksum of a baked file: what ``meshtool verify`` compares to see whether a
tool changed the positions or normals after the bake.

    record["checksum"] = face_geometry_checksum(faces, positions, vertex_normals)

Written by the bake into the record of every PLY and glTF output (docs/schema.md, "Geometry
checksum"); :mod:`meshtool.verify` recomputes it from the file as read.
"""

from __future__ import annotations

import numpy as np

__all__ = ["face_geometry_checksum", "parts_checksum", "checksum_placeholder", "CHECKSUM_PREFIX",
           "CHUNK_FACES"]

#: Prefix of the checksum string (the version of its definition).
CHECKSUM_PREFIX = "meshtool-faces-1:"

#: Faces per chunk (the checksum needs no copy of the whole mesh).
CHUNK_FACES = 1 << 14

_SEEDS = (np.uint64(0x9E3779B97F4A7C15), np.uint64(0xD1B54A32D192ED03))
_CANONICAL_NAN = np.uint32(0x7FC00000)


def _splitmix(z: np.ndarray) -> np.ndarray:
    """splitmix64's finalizer on uint64 arrays (wrapping arithmetic)."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def _row_hashes(rows: np.ndarray, seed: np.uint64) -> np.ndarray:
    """(F,) uint64 hash of (F, 9) uint64 rows."""
    h = np.full(len(rows), seed, dtype=np.uint64)
    for j in range(rows.shape[1]):
        h = _splitmix(h ^ (rows[:, j] + np.uint64(j + 1) * seed))
    return h


def face_geometry_checksum(faces, positions, vertex_normals=None, corner_normals=None) -> str:
    """A checksum of the faces as a renderer reads them, independent of face and vertex order.

    Parameters
    ----------
    faces : (F, 3) int
    positions : (V, 3) float
        As stored (dequantized), in mesh space; rounded to float32.
    vertex_normals : (V, 3) float, optional
        As stored (dequantized, not made unit); rounded to float32.
    corner_normals : (F, 3, 3) float, optional
        Used when ``vertex_normals`` is None (one normal per corner).

    Returns
    -------
    str
        ``"meshtool-faces-1:F:" + 32 hex digits``: per face, the 18 float32 values of its
        corners (3 positions, then 3 normals, corners in stored order; NaN as one canonical
        NaN) hashed to two 64-bit words (splitmix64 over the 9 little-endian 64-bit words),
        summed over the faces modulo 2^64. Reordering faces or re-indexing vertices (welding,
        splitting) keeps it; a changed bit of a position or normal, a changed corner order,
        or a face added or removed changes it (a change-detection code, not a seal against
        deliberate forgery). Computed :data:`CHUNK_FACES` faces at a time.
    """
    return parts_checksum([(faces, positions, vertex_normals, corner_normals)])


def checksum_placeholder(n_faces: int) -> str:
    """A string as long as the checksum of ``n_faces`` faces (its 32 hex digits zeros)."""
    return f"{CHECKSUM_PREFIX}{int(n_faces)}:{'0' * 32}"


def parts_checksum(parts) -> str:
    """:func:`face_geometry_checksum` of several meshes' faces together (one multiset), e.g.
    every triangle primitive of a glTF, each once: ``parts`` is an iterable of
    ``(faces, positions, vertex_normals, corner_normals)``."""
    total, sums = 0, [np.uint64(0), np.uint64(0)]
    for faces, positions, vertex_normals, corner_normals in parts:
        n, s0, s1 = _sums(faces, positions, vertex_normals, corner_normals)
        total += n
        with np.errstate(over="ignore"):
            sums = [np.uint64(sums[0] + s0), np.uint64(sums[1] + s1)]
    return f"{CHECKSUM_PREFIX}{total}:{int(sums[0]):016x}{int(sums[1]):016x}"


def _sums(faces, positions, vertex_normals, corner_normals):
    faces = np.asarray(faces)
    pos = np.asarray(positions)
    if pos.dtype not in (np.float32, np.float64) or not pos.dtype.isnative:
        pos = pos.astype(np.float64)   # the compiled pass rounds float64 rows to float32 itself
    vn = None if vertex_normals is None else np.asarray(vertex_normals, dtype="<f4")
    cn = None if vn is not None else np.asarray(corner_normals, dtype="<f4").reshape(-1, 3, 3)
    n = len(faces)
    if cn is not None and len(cn) != n:
        raise ValueError(f"{n} faces but {len(cn)} faces of corner normals")
    if faces.dtype not in (np.int32, np.int64):
        faces = faces.astype(np.int64)
    if not _cold(faces, pos, vn, cn):
        return (n, *_compiled_sums(faces, pos, vn, cn))
    if n and (faces.min() < 0 or faces.max() >= len(pos)):
        raise IndexError(f"face indices outside [0, {len(pos)})")
    with np.errstate(over="ignore"):             # beyond float32: inf, as the kernel
        pos = pos.astype("<f4", copy=False)
    return _numpy_sums(faces, pos, vn, cn)


def _bits_args(faces, pos, vn, cn):
    nrm = vn if vn is not None else cn.reshape(-1, 9)
    return (np.ascontiguousarray(faces), np.ascontiguousarray(pos),
            np.ascontiguousarray(nrm).view("<u4"), vn is None, *_SEEDS)


def _compiled_sums(faces, pos, vn, cn):
    """The sums over thread ranges of the faces (integer sums modulo 2^64: the same for any
    thread count)."""
    from ..kernels.checksum import face_hash_sums
    from ..kernels.jit import run_ranges
    f, p, nrm, per_corner, s0, s1 = _bits_args(faces, pos, vn, cn)

    def work(lo, hi):
        return face_hash_sums(f[lo:hi], p, nrm[lo:hi] if per_corner else nrm, per_corner,
                              s0, s1)

    sums = [np.uint64(0), np.uint64(0)]
    with np.errstate(over="ignore"):
        for ok, a, b in run_ranges(work, len(f)):
            if not ok:
                raise IndexError(f"face indices outside [0, {len(p)})")
            sums = [np.uint64(sums[0] + np.uint64(a)), np.uint64(sums[1] + np.uint64(b))]
    return sums[0], sums[1]


def _cold(faces, pos, vn, cn) -> bool:
    """Whether the numpy definition stands in (the same integers): the compiled kernel is not
    in numba's cache and the mesh is small (:func:`meshtool.kernels.jit.cold`), so a cold
    machine compiles nothing for a small bake."""
    from ..kernels import jit
    from ..kernels.checksum import face_hash_sums
    return jit.cold(len(faces), face_hash_sums, *_bits_args(
        faces[:0], pos[:0], None if vn is None else vn[:0], None if cn is None else cn[:0]))


def _numpy_sums(faces, pos, vn, cn):
    """The checksum's definition in numpy, :data:`CHUNK_FACES` faces at a time."""
    n = len(faces)
    sums = [np.uint64(0), np.uint64(0)]
    with np.errstate(over="ignore"):
        for s in range(0, n, CHUNK_FACES):
            f = faces[s:s + CHUNK_FACES]
            nrm = vn[f] if vn is not None else cn[s:s + CHUNK_FACES]
            rows = np.concatenate([pos[f].reshape(-1, 9), nrm.reshape(-1, 9)], axis=1)
            bits = rows.view("<u4")
            bits = np.where(np.isnan(rows), _CANONICAL_NAN, bits).astype("<u4")
            words = np.ascontiguousarray(bits).view("<u8")
            for k, seed in enumerate(_SEEDS):
                sums[k] = np.uint64(sums[k] + np.add.reduce(_row_hashes(words, seed),
                                                           dtype=np.uint64))
    return n, sums[0], sums[1]
