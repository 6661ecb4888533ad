"""Regenerate data/default.ply, the bundled default input (deterministic).

A smooth "blobby" closed surface: an icosphere (subdivision 5, 20,480 faces) displaced along
its normals by a few low-frequency spherical waves, plus a flat-bottomed cut so that the mesh has
both smooth regions (where faces may skip normalization) and a crease (where they may not).
Written as binary PLY without normals: meshtool computes them.

    python scripts/make_default_data.py
"""

from pathlib import Path

import numpy as np
import trimesh


def make() -> trimesh.Trimesh:
    s = trimesh.creation.icosphere(subdivisions=5, radius=1.0)
    v = np.asarray(s.vertices, dtype=np.float64)
    x, y, z = v.T
    r = 1.0 + 0.12 * np.sin(3 * x + 1.0) * np.cos(2 * y) + 0.08 * np.sin(4 * z + 2 * x) \
        + 0.05 * np.cos(5 * y - z)
    v = v * r[:, None]
    v[:, 2] = np.maximum(v[:, 2], -0.75)          # flat bottom: a crease ring
    return trimesh.Trimesh(v * np.array([1.0, 0.8, 0.9]), s.faces, process=False)


if __name__ == "__main__":
    out = Path(__file__).resolve().parent.parent / "data" / "default.ply"
    out.parent.mkdir(exist_ok=True)
    m = make()
    out.write_bytes(trimesh.exchange.ply.export_ply(m, encoding="binary", vertex_normal=False))
    print(f"wrote {out}: {len(m.vertices)} vertices, {len(m.faces)} faces")
