"""``meshtool.load``: read a file and settle its normals, giving a :class:`~meshtool.mesh.Mesh`."""

from __future__ import annotations

from typing import Literal

from .io import read_mesh
from .mesh import Mesh
from .normals import compute_normals

__all__ = ["load"]


def load(path, *, normals: Literal["auto", "file", "area", "angle", "uniform"] = "auto",
         crease_angle_deg: float | None = None) -> Mesh:
    """Load a mesh file (PLY, OBJ, STL, OFF, glTF, GLB) with per-corner normals.

    Parameters
    ----------
    path : str or PathLike
    normals : {"auto", "file", "area", "angle", "uniform"}
        ``auto``: authored normals where the file has them (made unit; zero/NaN ones computed
        with angle weighting, with a warning), else angle-weighted. ``file``: authored normals
        required (error if absent). Others: computed with that weighting (libigl).
    crease_angle_deg : float, optional
        Split corner normals at edges whose dihedral angle exceeds this (computed normals only).

    Returns
    -------
    Mesh
        ``vertices`` (V, 3), ``faces`` (F, 3) and ``corner_normals`` (F, 3, 3), in file face order.

    Raises
    ------
    MeshtoolError
        With a message naming the file and the problem.
    """
    raw = read_mesh(path)
    return compute_normals(raw, normals=normals, crease_angle_deg=crease_angle_deg)
