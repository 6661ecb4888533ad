"""The batch's one seam to the single-mesh bake: every name the batch takes from it.

:func:`bake_file` is the one call that bakes one local file into its output(s); the batch
(:mod:`.bakefiles`) calls nothing else of the bake. It returns a :class:`FileBake`: the
statistics, the warnings, what the output format could not hold (``dropped``) and every file
written (main output first, then its companions), so that resume can check them.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np

from ..bake import SCHEMA_VERSION, BakeParameters, FileBake, json_safe
from ..bake import bake_file as _bake_file
from ..bake.save import _input_stamp as input_stamp
from ..bake.save import check_gltf_layout
from ..guard import flags_digest

__all__ = ["FileBake", "bake_file", "flags_digest", "SCHEMA_VERSION", "BakeParameters",
           "json_safe", "input_stamp", "GLTF_FORMATS", "read_output_record",
           "check_gltf_layout"]

GLTF_FORMATS = ("gltf", "glb")


def read_output_record(path) -> dict | None:
    """The meshtool record of an output (PLY header, glTF ``asset.extras``, USD
    ``customLayerData``), or None."""
    ext = Path(path).suffix.lower()
    if ext == ".ply":
        from ..io.ply_write import read_ply_record
        return read_ply_record(path)
    if ext in (".gltf", ".glb"):
        from ..gltf.document import read_record
        return read_record(path)
    if ext in (".usd", ".usda", ".usdc"):
        from ..io.usd_read import read_usd_record
        return read_usd_record(path)
    return None


def bake_file(src, dst, params: BakeParameters, *, fmt: str, layout: str, scene=None,
              asset_root=None, skip_outside_resources: bool = False) -> FileBake:
    """Bake the local file ``src`` into ``dst`` (atomically) with ``params``:
    :func:`meshtool.bake.bake_file`, the one single-mesh bake (flags decided there only).

    Returns
    -------
    FileBake
        ``files`` as paths (main output first), ``flags_sha256`` for PLY outputs.

    Raises
    ------
    MeshtoolError
        The file cannot be read, baked or written.
    """
    return _bake_file(src, dst, params=params, fmt=fmt, layout=layout, scene=scene,
                      asset_root=asset_root, skip_outside_resources=skip_outside_resources)


def file_entries(files, root) -> list[dict]:
    """``[{"name", "size", "sha256"}]`` of written files, names relative to ``root``.

    The main output of a PLY is checked by its flags (:func:`flags_digest`), so its entry has
    no whole-file checksum; every other file has one (``sha256`` of its bytes).
    """
    out = []
    for k, f in enumerate(files):
        st = os.stat(f)
        entry = {"name": os.path.relpath(f, root).replace(os.sep, "/"), "size": st.st_size}
        if not (k == 0 and f.lower().endswith(".ply")):
            entry["sha256"] = sha256_file(f)
        out.append(entry)
    return out


def sha256_file(path, chunk: int = 1 << 22) -> str:
    """sha256 of a file's bytes (hex), read in chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while True:
            b = fh.read(chunk)
            if not b:
                break
            h.update(b)
    return h.hexdigest()


def read_ply_flags(path) -> np.ndarray | None:
    """The ``normalize`` face property of a PLY output as (F,) bool (None when absent).

    Raises
    ------
    OSError, ValueError
        The file cannot be read or parsed (resume then rebakes it).
    """
    from plyfile import PlyData
    try:
        ply = PlyData.read(str(path), known_list_len={"face": {"vertex_indices": 3}})
    except Exception:  # noqa: BLE001 - not all triangles: the generic list reader
        ply = PlyData.read(str(path))
    if "face" not in ply or "normalize" not in ply["face"].data.dtype.names:
        return None
    return ~(np.asarray(ply["face"]["normalize"], dtype=np.float64) == 0.0)
