"""Signed normalized (snorm) quantization of normals, as glTF optimizers store them.

Arrays in, arrays out. :func:`snorm_quantize` is meshoptimizer's ``meshopt_quantizeSnorm``
(``src/meshoptimizer.h``), which gltfpack applies to every NORMAL component
(``gltf/stream.cpp``, ``encodeSnorm``): clamp to [-1, 1], scale by ``2^(N-1) - 1``, add 0.5
away from zero, truncate; every operation in float32. :func:`snorm_dequantize` is what a
glTF reader makes of an N-bit snorm value (KHR_mesh_quantization, ``max(c / (2^(N-1)-1), -1)``),
held as float32 as a renderer holds it. docs/numerics.md ("Quantized normals") has the proof
of :func:`quantization_margin` and what gltfpack writes for each ``-vn N``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["NORMAL_BITS", "snorm_scale", "snorm_quantize", "snorm_dequantize",
           "quantized_normals", "quantization_margin"]

#: Bit counts ``--normal-bits`` accepts.
NORMAL_BITS = (8, 10, 12, 16)


def snorm_scale(bits: int) -> int:
    """``2^(N-1) - 1``: the integer that stands for 1.0 in an N-bit snorm value."""
    if not 2 <= int(bits) <= 16:
        raise ValueError(f"snorm bits must be in [2, 16], got {bits}")
    return (1 << (int(bits) - 1)) - 1


def snorm_quantize(values, bits: int) -> np.ndarray:
    """N-bit snorm integers of float values, bit for bit as ``meshopt_quantizeSnorm``.

    Parameters
    ----------
    values : (...,) float array
        Cast to float32 first (gltfpack reads float32 attributes).
    bits : int
        N in [2, 16].

    Returns
    -------
    (...,) int32
        In ``[-(2^(N-1)-1), 2^(N-1)-1]``; NaN gives 0 (C's ``int(NaN)`` is undefined;
        meshtool's faces with NaN normals always normalize anyway).

    Notes
    -----
    ``int(clamp(v, -1, 1) * scale + (v >= 0 ? 0.5 : -0.5))`` in float32: the product and the
    sum are each rounded to float32 (no fused multiply-add: gltfpack's npm build is
    WebAssembly, which has none), then truncated toward zero.
    """
    v = np.asarray(values, dtype=np.float32)
    scale = np.float32(snorm_scale(bits))
    with np.errstate(invalid="ignore"):
        rnd = np.where(v >= 0, np.float32(0.5), np.float32(-0.5)).astype(np.float32)
        c = np.minimum(np.maximum(v, np.float32(-1)), np.float32(1))
        x = (c * scale).astype(np.float32) + rnd
        x = np.where(np.isfinite(x), x, 0).astype(np.float32)
    return np.trunc(x).astype(np.int32)


def snorm_dequantize(q, bits: int) -> np.ndarray:
    """Float32 values of N-bit snorm integers: ``max(q / (2^(N-1) - 1), -1)``.

    The division is made in float64 and rounded once to float32 (what meshtool's glTF reader
    and :mod:`meshtool.verify` compute; a GPU's own conversion agrees to one float32 ulp).
    """
    x = np.asarray(q, dtype=np.float64) / float(snorm_scale(bits))
    return np.maximum(x, -1.0).astype(np.float32)


def quantized_normals(normals, bits: int) -> np.ndarray:
    """Normals as a reader decodes them after N-bit snorm quantization (float32, same shape).

    Not made unit: the criteria of these values are what a renderer that skips
    normalization shows (:func:`meshtool.kernels.bake_stats.face_eta_bound_stored`).
    """
    return snorm_dequantize(snorm_quantize(normals, bits), bits)


def quantization_margin(bits: int) -> float:
    """Largest distance between a unit vector and its N-bit snorm quantization: ``sqrt(3)/2 *
    step``, ``step = 1 / (2^(N-1) - 1)`` (each component moves by at most half a step).

    The exact bound of the quantized corner normals is at most the bound of the unquantized
    ones plus this (docs/numerics.md), for any rounding within half a step.
    """
    return float(np.sqrt(3.0) / 2.0 / snorm_scale(bits))
