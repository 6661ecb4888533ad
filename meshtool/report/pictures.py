"""Pictures of a mesh for the report: faces coloured by flag (matplotlib), renderer images.

The flag picture is drawn with matplotlib from an orthographic view: polygons sorted back to
front (painter's algorithm) for meshes up to :data:`MAX_POLYGONS` faces; above that, faces are
smaller than a pixel anyway and each face is drawn as the pixel of its centroid, the nearest
face winning (a z-buffer of centroids), which takes a fraction of the time.

Every picture and plot of the report is encoded by :func:`encode_png` (Pillow): grey images as
8-bit greyscale, colour ones as a 256-colour palette by median cut (lossless up to 256
colours, lossy for the antialiased plots). About a third of the bytes of matplotlib's RGBA
PNGs (docs/report.md).
"""

from __future__ import annotations

import io

import numpy as np

__all__ = ["flag_classes", "flag_picture", "render_pictures", "png_bytes", "encode_png",
           "FLAG_CLASSES"]

#: Faces drawn as polygons up to this count; above it as centroid pixels.
MAX_POLYGONS = 150_000

#: (key, label, RGB) of the classes in the flag picture.
FLAG_CLASSES = (
    ("skip_both", "skips with eta and bound", (0.17, 0.63, 0.17)),
    ("skip_bound_only", "skips with bound only", (0.12, 0.47, 0.71)),
    ("normalize", "must normalize", (0.84, 0.15, 0.16)),
    ("undefined", "degenerate / undefined", (0.55, 0.55, 0.55)),
)


def flag_classes(eta, bound, face_degenerate, threshold):
    """Class index per face (0..3 as in :data:`FLAG_CLASSES`) and the count per class.

    Decisions use :func:`meshtool.guard.skip_allowed`; degenerate faces and undefined values
    (+inf) are class 3.
    """
    from ..guard import skip_allowed
    eta = np.asarray(eta)
    bound = np.asarray(bound)
    undefined = np.asarray(face_degenerate, dtype=bool) | ~np.isfinite(bound) | ~np.isfinite(eta)
    se = skip_allowed(eta, threshold)
    sb = skip_allowed(bound, threshold)
    cls = np.full(len(eta), 2, dtype=np.int8)
    cls[sb] = 1
    cls[se & sb] = 0
    cls[undefined] = 3
    counts = {key: int(np.count_nonzero(cls == i)) for i, (key, _, _) in enumerate(FLAG_CLASSES)}
    return cls, counts


def _view(vertices):
    """Centre, scale to the unit ball and rotate to a three-quarter view (y up)."""
    v = np.asarray(vertices, dtype=np.float64)
    finite = np.isfinite(v).all(axis=1)
    if not finite.any():
        return np.zeros_like(v)
    lo, hi = v[finite].min(axis=0), v[finite].max(axis=0)
    c = (lo + hi) / 2
    r = np.linalg.norm(v[finite] - c, axis=1).max()
    r = r if r > 0 else 1.0
    yaw, pitch = np.radians(35.0), np.radians(25.0)
    ry = np.array([[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]])
    rx = np.array([[1, 0, 0], [0, np.cos(pitch), -np.sin(pitch)], [0, np.sin(pitch), np.cos(pitch)]])
    return ((v - c) / r) @ (rx @ ry).T


def encode_png(image) -> bytes:
    """Compact PNG bytes of an (H, W) or (H, W, 3|4) uint8 image.

    Grey (all channels equal): 8-bit greyscale, lossless. Colour: a 256-colour palette by
    Pillow's median cut, no dithering, lossless for images of at most 256 colours (the flag
    pictures, the heat maps) and lossy above (the antialiased plots, whose numbers are all in
    ``report.json``). An alpha channel is composited onto white (the page's background).
    """
    from PIL import Image

    a = np.asarray(image)
    if a.dtype != np.uint8 or a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in (3, 4)):
        raise ValueError(f"image must be (H, W[, 3 or 4]) uint8, got {a.shape} {a.dtype}")
    if a.ndim == 3 and a.shape[2] == 4:
        alpha = a[..., 3:].astype(np.uint16)
        a = ((a[..., :3].astype(np.uint16) * alpha + 255 * (255 - alpha) + 127) // 255
             ).astype(np.uint8)
    if a.ndim == 3 and (a[..., 0] == a[..., 1]).all() and (a[..., 1] == a[..., 2]).all():
        a = a[..., 0]
    img = Image.fromarray(np.ascontiguousarray(a))                       # mode L or RGB
    if a.ndim == 3:
        # median cut keeps every colour of an image that has at most 256 (a box per colour)
        img = img.quantize(256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    buf = io.BytesIO()
    img.save(buf, format="PNG", compress_level=6)
    return buf.getvalue()


def png_bytes(fig, *, tight: bool = False) -> bytes:
    """A matplotlib figure as compact PNG bytes (:func:`encode_png`), and close it
    (``tight``: tight_layout first)."""
    import matplotlib.pyplot as plt
    if tight:
        fig.tight_layout(pad=0.6)
    try:
        fig.canvas.draw()
        rgba = np.asarray(fig.canvas.buffer_rgba())
        return encode_png(rgba)
    finally:
        plt.close(fig)


def flag_picture(vertices, faces, classes, *, size=(360, 360), title=None) -> tuple[bytes, str]:
    """PNG of the faces coloured by class, shaded by the facing ratio.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
    classes : (F,) int8, from :func:`flag_classes`
    size : (W, H) pixels

    Returns
    -------
    png : bytes
    method : {"polygons", "centroids"}
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Patch

    w, h = size
    v = _view(vertices)
    f = np.asarray(faces, dtype=np.int64)
    tri = v[f]                                            # (F, 3, 3)
    with np.errstate(all="ignore"):
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        nz = np.abs(n[:, 2]) / np.linalg.norm(n, axis=1)
    shade = 0.3 + 0.7 * np.nan_to_num(nz, nan=0.5)
    palette = np.array([c for _, _, c in FLAG_CLASSES])
    rgb = np.clip(palette[np.asarray(classes, dtype=np.int64)] * shade[:, None], 0, 1)
    depth = tri[:, :, 2].mean(axis=1)
    good = np.isfinite(tri).all(axis=(1, 2))

    fig = plt.figure(figsize=(w / 100, h / 100), dpi=100)
    top = 0.92 if title else 1.0
    ax = fig.add_axes([0, 0.13, 1, top - 0.13])                # legend below the mesh
    ax.set_axis_off()
    ax.set_xlim(-1.05, 1.05)
    ax.set_ylim(-1.05, 1.05)
    ax.set_aspect("equal")
    idx = np.flatnonzero(good)
    if len(idx) <= MAX_POLYGONS:
        method = "polygons"
        order = idx[np.argsort(depth[idx], kind="stable")]      # far (small z) first
        ax.add_collection(PolyCollection(tri[order, :, :2], facecolors=rgb[order],
                                         edgecolors="none", antialiaseds=False))
    else:
        method = "centroids"
        res = max(w, h)
        c = tri[idx].mean(axis=1)
        px = np.clip(((c[:, 0] + 1.05) / 2.1 * res).astype(np.int64), 0, res - 1)
        py = np.clip(((c[:, 1] + 1.05) / 2.1 * res).astype(np.int64), 0, res - 1)
        pix = py * res + px
        order = np.lexsort((-c[:, 2], pix))                     # per pixel, nearest first
        first = np.ones(len(order), dtype=bool)
        first[1:] = pix[order][1:] != pix[order][:-1]
        win = order[first]
        img = np.ones((res * res, 4))
        img[:, 3] = 0
        img[pix[win], :3] = rgb[idx[win]]
        img[pix[win], 3] = 1
        ax.imshow(img.reshape(res, res, 4), origin="lower", extent=(-1.05, 1.05, -1.05, 1.05),
                  interpolation="nearest")
    if title:
        fig.suptitle(title, fontsize=8)
    handles = [Patch(color=c, label=lab) for _, lab, c in FLAG_CLASSES]
    fig.legend(handles=handles, loc="lower center", ncol=2, fontsize=6.5, frameon=False)
    return png_bytes(fig), method


def render_pictures(mesh, normalize, *, size=(320, 320)):
    """Renderer images (reference, adaptive, error heat map, flags) when meshtool.render exists.

    Returns
    -------
    images : dict[str, bytes]
        PNG bytes by image name (empty when the renderer is not available).
    info : dict
        ``{"available": bool, "note": str, "metrics": dict, "warnings": list of str}``
        (what the shading leaves out: :func:`meshtool.render.core.material_warnings`).
    """
    try:
        from ..render import render_views
    except ImportError as exc:
        return {}, {"available": False,
                    "note": f"renderer not available ({exc}); pictures of the shading "
                            "simulator will appear once meshtool.render exists"}
    try:
        rr = render_views(mesh, normalize=np.asarray(normalize, dtype=bool), scene=None,
                          size=tuple(size), methods=("exact", "adaptive"))
        images = {}
        for name, arr in dict(rr.images).items():
            images[name] = encode_png(np.asarray(arr))
        return images, {"available": True, "note": "", "metrics": dict(rr.metrics),
                        "warnings": list(rr.warnings)}
    except Exception as exc:  # noqa: BLE001 - a renderer failure is a note in the page
        return {}, {"available": False, "note": f"renderer failed: {type(exc).__name__}: {exc}"}
