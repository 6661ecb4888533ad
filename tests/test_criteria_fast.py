"""The compiled kernels (numba) give the numpy reference's results, in float32 and float64."""

from __future__ import annotations

import numpy as np
import pytest

import meshtool
from meshtool.kernels import criteria as ref

fast = pytest.importorskip("meshtool.kernels.criteria_fast")

NAMES = ("face_eta", "face_eta_naive", "face_eta_linear", "face_eta_quadratic", "face_bound")


def corpus(rng):
    parts = []
    for spread in (1e-6, 1e-4, 1e-2, 0.3, 1.0, 5.0):
        base = rng.normal(size=(400, 1, 3))
        cn = base + spread * rng.normal(size=(400, 3, 3))
        cn /= np.linalg.norm(cn, axis=2, keepdims=True)
        cn[::3] *= rng.uniform(0.5, 1.5, size=(len(cn[::3]), 3, 1))
        parts.append(cn)
    special = np.array([
        [[0, 0, 1.0], [0, 0, 1.0], [0, 0, 1.0]],
        [[0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0]],
        [[0, 0, 1.0], [0, 0, 1.0], [0, 1.0, 0]],
        [[0, 0, np.nan], [0, 0, 1.0], [0, 1.0, 0]],
        [[0, 0, 0.0], [0, 0, 1.0], [0, 1.0, 0]],
        [[0, 0, np.inf], [0, 0, 1.0], [0, 1.0, 0]],
        [[0, 0, 1.0], [0, 0, 2.0], [0, 0, 3.0]],
    ])
    return np.concatenate(parts + [special])


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("name", NAMES)
def test_fast_equals_reference(name, dtype):
    cn = corpus(np.random.default_rng(5)).astype(dtype)
    a = getattr(ref, name)(cn)
    b = getattr(fast, name)(cn)
    assert b.dtype == dtype and b.shape == (len(cn),)
    assert np.array_equal(np.isinf(a), np.isinf(b)) and not np.isnan(b).any()
    fin = np.isfinite(a)
    # same operations in the same order: equal to an ulp or two
    np.testing.assert_array_max_ulp(a[fin], b[fin], maxulp=2)


def test_face_all_and_record_equal_single_kernels():
    cn = corpus(np.random.default_rng(6))
    outs = fast.face_all(cn)
    for name, out in zip(NAMES, outs):
        np.testing.assert_array_equal(out, getattr(fast, name)(cn))
    crit = meshtool.face_criteria(cn)
    np.testing.assert_array_equal(crit.bound, outs[4])
    np.testing.assert_array_equal(crit.eta, outs[0])


def test_non_contiguous_input():
    cn = corpus(np.random.default_rng(8))
    view = np.asfortranarray(cn)[::2]
    np.testing.assert_array_equal(fast.face_eta(view), ref.face_eta(cn[::2]))
    np.testing.assert_array_equal(fast.face_bound(view), ref.face_bound(cn[::2]))


def test_read_ceiling_sums_the_nine_numbers():
    cn = corpus(np.random.default_rng(9))[:100]
    np.testing.assert_allclose(fast.face_read_ceiling(cn), cn.reshape(-1, 9).sum(axis=1),
                               rtol=1e-12)
