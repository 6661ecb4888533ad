"""Images: a dependency-free PNG writer, error heat maps and the side-by-side comparison."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from ..errors import BadParameterError, MeshtoolError

__all__ = ["write_png", "read_png", "heat_map", "gray_rgb", "write_compare"]


def _chunk(tag: bytes, data: bytes) -> bytes:
    return (struct.pack(">I", len(data)) + tag + data
            + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF))


def write_png(path, image) -> Path:
    """Write an (H, W, 3) or (H, W) uint8 image as an 8-bit PNG (zlib, filter 0)."""
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
        raise BadParameterError(f"PNG image must be (H, W[, 3]) uint8, got {img.shape} {img.dtype}")
    h, w = img.shape[:2]
    colour = 2 if img.ndim == 3 else 0
    raw = np.zeros((h, 1 + w * (3 if colour == 2 else 1)), dtype=np.uint8)
    raw[:, 1:] = img.reshape(h, -1)
    data = (b"\x89PNG\r\n\x1a\n"
            + _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, colour, 0, 0, 0))
            + _chunk(b"IDAT", zlib.compress(raw.tobytes(), 6))
            + _chunk(b"IEND", b""))
    path = Path(path)
    try:
        path.write_bytes(data)
    except OSError as exc:
        raise MeshtoolError(f"cannot write image: {exc.strerror}", path) from exc
    return path


def read_png(path) -> np.ndarray:
    """Read back an 8-bit PNG written by :func:`write_png` (filter type 0 only)."""
    data = Path(path).read_bytes()
    pos = 8
    idat = b""
    w = h = colour = None
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos:pos + 4])
        tag = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + n]
        if tag == b"IHDR":
            w, h, _, colour = struct.unpack(">IIBB", body[:10])
        elif tag == b"IDAT":
            idat += body
        pos += 12 + n
    ch = 3 if colour == 2 else 1
    raw = np.frombuffer(zlib.decompress(idat), dtype=np.uint8).reshape(h, 1 + w * ch)
    if raw[:, 0].any():
        raise MeshtoolError("only PNG filter type 0 is supported", path)
    img = raw[:, 1:].reshape(h, w, ch) if ch == 3 else raw[:, 1:].reshape(h, w)
    return img.copy()


def gray_rgb(gray_u8) -> np.ndarray:
    """(H, W) uint8 -> (H, W, 3) uint8."""
    return np.repeat(np.asarray(gray_u8)[..., None], 3, axis=2)


def heat_map(err, covered, *, vmax=None, cmap="inferno"):
    """Colour (H, W) errors on a linear scale [0, vmax] (vmax = largest error); (H, W, 3) uint8.

    Pixels not covered are black. Returns (image, vmax).
    """
    from matplotlib import colormaps

    e = np.asarray(err, dtype=np.float64)
    if vmax is None:
        vmax = float(e[covered].max()) if covered.any() else 0.0
    scale = vmax if vmax > 0 else 1.0
    rgba = colormaps[cmap](np.clip(e / scale, 0, 1))
    rgb = np.rint(rgba[..., :3] * 255).astype(np.uint8)
    rgb[~covered] = 0
    return rgb, vmax


def write_compare(path, reference, image, err, covered, *, method: str, vmax=None,
                  title: str | None = None) -> Path:
    """Reference, method and error heat map side by side, with a colour bar (matplotlib)."""
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    e = np.where(covered, np.asarray(err, dtype=np.float64), np.nan)
    if vmax is None:
        vmax = float(np.nanmax(e)) if covered.any() else 0.0
    h, w = reference.shape[:2]
    fig, axes = plt.subplots(1, 3, figsize=(3 * 4 * w / max(w, h) + 1.2, 4 * h / max(w, h) + 0.6),
                             dpi=max(100, int(max(w, h) / 4)))
    axes[0].imshow(reference, interpolation="nearest")
    axes[0].set_title("exact (reference)")
    axes[1].imshow(image, interpolation="nearest")
    axes[1].set_title(method)
    cmap = matplotlib.colormaps["inferno"].with_extremes(bad="black")
    im = axes[2].imshow(e, cmap=cmap, vmin=0, vmax=vmax if vmax > 0 else 1e-12,
                        interpolation="nearest")
    axes[2].set_title("relative error |I - I_ref| / I_ref")
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.colorbar(im, ax=axes[2], fraction=0.046, pad=0.04)
    if title:
        fig.suptitle(title)
    path = Path(path)
    try:
        fig.savefig(path, bbox_inches="tight")
    except OSError as exc:
        raise MeshtoolError(f"cannot write image: {exc.strerror}", path) from exc
    finally:
        plt.close(fig)
    return path
