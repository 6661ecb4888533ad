"""``meshtool.load``: read a file and settle its normals, giving a :class:`~meshtool.mesh.Mesh`."""

from __future__ import annotations

from typing import Literal

from .io import read_mesh
from .mesh import Mesh
from .normals import CreaseAngle, check_crease_angle, compute_normals

__all__ = ["load"]


def load(path, *, normals: Literal["auto", "file", "area", "angle", "uniform"] = "auto",
         crease_angle_deg: CreaseAngle = "auto") -> Mesh:
    """Load a mesh file (PLY, OBJ, STL, OFF, glTF, GLB) with per-corner normals.

    Parameters
    ----------
    path : str or PathLike
    normals : {"auto", "file", "area", "angle", "uniform"}
        ``auto``: authored normals where the file has usable ones (made unit; zero/NaN ones
        computed with angle weighting, with a warning), else computed (see below). ``file``:
        authored normals required (error if absent). Others: computed with that weighting
        (libigl).
    crease_angle_deg : "auto", None or float, optional
        Split computed corner normals at edges whose dihedral angle exceeds this. ``"auto"``
        (default): 30 degrees where normals are computed for lack of file normals (not glTF),
        else none; None: never (:func:`meshtool.normals.effective_crease_angle`).

    Returns
    -------
    Mesh
        ``vertices`` (V, 3), ``faces`` (F, 3) and ``corner_normals`` (F, 3, 3), in file face order.

    Raises
    ------
    MeshtoolError
        With a message naming the file and the problem.
    """
    check_crease_angle(crease_angle_deg)      # the options before the file is read
    raw = read_mesh(path)
    return compute_normals(raw, normals=normals, crease_angle_deg=crease_angle_deg)
