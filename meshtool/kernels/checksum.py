"""Compiled per-face hash sums of the geometry checksum (:mod:`meshtool.io.checksum`).

One pass over the faces: per face, the 18 float32 values of its corners (3 positions, then 3
normals, corners in stored order; NaN as one canonical NaN) as 9 little-endian 64-bit words,
hashed with splitmix64 under two seeds and summed modulo 2^64. The same integers, bit for
bit, as the numpy definition in :mod:`meshtool.io.checksum` (integer arithmetic only; the
sums are associative, so the order of the faces does not matter).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import jit as _jit  # noqa: F401  (numba's threading layer is configured there)

__all__ = ["face_hash_sums"]

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S32 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(32)
_EXP = np.uint32(0x7F800000)
_MANT = np.uint32(0x007FFFFF)
_NAN = np.uint32(0x7FC00000)


@njit(cache=True, nogil=True, inline="always")
def _splitmix(z):
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True, nogil=True, inline="always")
def _canonical(b):
    if (b & _EXP) == _EXP and (b & _MANT) != 0:
        return _NAN
    return b


#: Faces hashed together: their 9 words are gathered first, then every round of the hash
#: runs over the block, independent lanes the compiler vectorizes (the hash of one face is a
#: chain of 9 dependent rounds per seed). 21M faces: 0.30 s against 0.68 s face by face
#: (one thread).
BLOCK = 64


@njit(cache=True, nogil=True)
def face_hash_sums(faces, positions, normal_bits, per_corner, seed0, seed1):
    """Sums over the faces of the two 64-bit face hashes.

    Parameters
    ----------
    faces : (F, 3) int32 or int64
    positions : (V, 3) float32 or float64
        Rounded to float32 here, one value at a time (as ``astype(float32)`` rounds: no
        (V, 3) float32 copy of float64 positions).
    normal_bits : (V, 3) or (F, 9) uint32
        float32 normals' bits, per vertex, or per face corner when ``per_corner``.
    per_corner : bool
    seed0, seed1 : uint64

    Returns
    -------
    (bool, uint64, uint64)
        False (and the sums of the blocks before) when a face index is outside the vertices.
    """
    words = np.empty((9, BLOCK), dtype=np.uint64)
    h0 = np.empty(BLOCK, dtype=np.uint64)
    h1 = np.empty(BLOCK, dtype=np.uint64)
    bits = np.empty(18, dtype=np.uint32)
    corner = np.empty(3, dtype=np.float32)
    corner_bits = corner.view(np.uint32)
    total0 = np.uint64(0)
    total1 = np.uint64(0)
    n_vertices = positions.shape[0]
    n_faces = faces.shape[0]
    for start in range(0, n_faces, BLOCK):
        m = min(BLOCK, n_faces - start)
        for i in range(m):
            f = start + i
            for c in range(3):
                v = faces[f, c]
                if v < 0 or v >= n_vertices or (not per_corner and v >= normal_bits.shape[0]):
                    return False, total0, total1
                for k in range(3):
                    corner[k] = positions[v, k]
                for k in range(3):
                    bits[3 * c + k] = _canonical(corner_bits[k])
                    if per_corner:
                        bits[9 + 3 * c + k] = _canonical(normal_bits[f, 3 * c + k])
                    else:
                        bits[9 + 3 * c + k] = _canonical(normal_bits[v, k])
            for j in range(9):
                words[j, i] = np.uint64(bits[2 * j]) | (np.uint64(bits[2 * j + 1]) << _S32)
        for i in range(m):
            h0[i] = seed0
            h1[i] = seed1
        for j in range(9):
            k0 = np.uint64(j + 1) * seed0
            k1 = np.uint64(j + 1) * seed1
            for i in range(m):
                h0[i] = _splitmix(h0[i] ^ (words[j, i] + k0))
                h1[i] = _splitmix(h1[i] ^ (words[j, i] + k1))
        for i in range(m):
            total0 += h0[i]
            total1 += h1[i]
    return True, total0, total1
