"""The compiled vertex split of crease-split normals (meshtool.kernels.split): its numpy
stand-in gives the same arrays, every corner reads its own normal, and the new vertices come
in the documented order."""

from __future__ import annotations

import numpy as np
import pytest

from meshtool.io.vertex_split import split_corners
from meshtool.kernels import split


def _case(seed: int, n_faces: int = 3000, n_vertices: int = 900, apex: int = 0):
    """Random faces, normals drawn from a few per vertex (so corners share some), NaN rows,
    unused vertices, and optionally an apex vertex in ``apex`` faces, each with its own
    normal (more than the kernel's linear scan handles)."""
    rng = np.random.default_rng(seed)
    f = rng.integers(0, n_vertices, (n_faces, 3)).astype(np.int32)
    palette = rng.standard_normal((n_vertices, 3, 3)).astype(np.float32)
    palette[:, 2, :2] = palette[:, 0, :2]       # a normal that differs in z only
    pick = rng.integers(0, 3, (n_faces, 3))
    cn = palette[f, pick]
    cn[rng.random((n_faces, 3)) < 0.01] = np.nan
    if apex:        # two apexes (vertices 0 and 1) with the same normals, each its own set
        f[:apex, 0], f[apex:2 * apex, 0] = 0, 1
        cn[:apex, 0] = rng.standard_normal((apex, 3)).astype(np.float32)
        cn[apex // 2, 0] = cn[1, 0]             # a repeat among them
        cn[apex:2 * apex, 0] = cn[:apex, 0]
    return f, cn


@pytest.mark.parametrize("seed, apex", [(0, 0), (1, 0), (2, 200), (3, split.SCAN_CORNERS + 1)])
def test_compiled_equals_numpy(seed, apex):
    f, cn = _case(seed, apex=apex)
    fv, bits = f.reshape(-1), cn.reshape(-1, 3).view(np.uint32)
    n_v = int(fv.max()) + 1
    ids = np.empty(len(fv), dtype=np.int64)
    first = np.empty(n_v, dtype=np.int64)
    _, rep = split._kernel()(fv, bits, n_v, ids, first)
    ids2, first2, rep2 = split.split_ids_numpy(fv, bits, n_v)
    assert ids.tobytes() == ids2.tobytes()
    assert first.tobytes() == first2.tobytes()
    assert rep.tobytes() == rep2.tobytes()


@pytest.mark.parametrize("apex", [0, 200])
def test_every_corner_reads_its_normal_in_the_documented_order(apex):
    f, cn = _case(4, apex=apex)
    nf, src, vn = split_corners(f, cn)
    bits = cn.view(np.uint32)
    assert vn[nf].view(np.uint32).tobytes() == bits.tobytes()       # its own normal, bits
    np.testing.assert_array_equal(src[nf], f)                       # its own position
    fv = f.reshape(-1)
    pairs = {(int(v), b.tobytes()) for v, b in zip(fv, bits.reshape(-1, 3))}
    assert len(src) == len(pairs)                                   # one vertex per pair
    used = np.unique(fv)
    assert src[:len(used)].tolist() == used.tolist()                # kept, in vertex order
    # the new ones: by vertex, then by the corner where the normal first appears
    flat = nf.reshape(-1)
    first_corner = [int(np.flatnonzero(flat == k)[0]) for k in range(len(used), len(src))]
    order = list(zip(src[len(used):].tolist(), first_corner))
    assert order == sorted(order)
    assert apex == 0 or (src == 0).sum() > split.SCAN_CORNERS


def test_nothing_split_and_empty():
    f = np.array([[0, 1, 2], [0, 2, 3]])
    cn = np.zeros((2, 3, 3), np.float32)
    cn[..., 2] = 1
    nf, src, vn = split_corners(f, cn)
    assert nf.tolist() == f.tolist() and src.tolist() == [0, 1, 2, 3]
    nf, src, vn = split_corners(np.zeros((0, 3), int), np.zeros((0, 3, 3), np.float32))
    assert nf.shape == (0, 3) and len(src) == 0 and vn.shape == (0, 3)
