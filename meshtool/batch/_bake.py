"""The batch's one seam to the single-mesh bake: every name the batch takes from it.

:func:`bake_file` is the one call that bakes one local file into its output(s); the batch
(:mod:`.bakefiles`) calls nothing else of the bake. It returns a :class:`FileBake`: the
statistics, the warnings, what the output format could not hold (``dropped``) and every file
written (main output first, then its companions), so that resume can check them.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, replace
from pathlib import Path
from urllib.parse import unquote, urlparse

import numpy as np

from ..guard import flags_digest
from ..pipeline import (SCHEMA_VERSION, BakeParameters, _GLTF_FORMATS, _input_stamp, _json_safe,
                        bake, save)

__all__ = ["FileBake", "bake_file", "flags_digest", "companions", "SCHEMA_VERSION",
           "BakeParameters", "json_safe", "input_stamp", "GLTF_FORMATS", "read_output_record"]

json_safe = _json_safe
input_stamp = _input_stamp
GLTF_FORMATS = _GLTF_FORMATS


@dataclass(frozen=True)
class FileBake:
    """What baking one file gave.

    Attributes
    ----------
    stats : dict
        :class:`~meshtool.pipeline.BakeStats` as JSON (totals over a glTF's primitives).
    warnings : tuple of str
    dropped : tuple of str
        What the output format could not hold (nothing dropped silently).
    files : tuple of str
        Every file written: the main output first, then its companions (buffers, images).
    flags_sha256 : str or None
        :func:`flags_digest` of the per-face flags written, when known (PLY outputs).
    """

    stats: dict
    warnings: tuple = ()
    dropped: tuple = ()
    files: tuple = ()
    flags_sha256: str | None = None


def companions(path) -> list[str]:
    """The local files a written glTF references (buffers, images), existing or not; [] for
    other formats. Data URIs and URLs are not files."""
    p = Path(path)
    if p.suffix.lower() != ".gltf":
        return []
    try:
        doc = json.loads(p.read_bytes().decode("utf-8"))
    except (OSError, ValueError):
        return []
    out = []
    for key in ("buffers", "images"):
        for item in doc.get(key, []) if isinstance(doc, dict) else []:
            uri = item.get("uri") if isinstance(item, dict) else None
            if not isinstance(uri, str) or uri.startswith("data:") or urlparse(uri).scheme:
                continue
            q = str(p.parent / unquote(uri))
            if q not in out:
                out.append(q)
    return out


def read_output_record(path) -> dict | None:
    """The meshtool record of an output (PLY header, glTF ``asset.extras``), or None."""
    ext = Path(path).suffix.lower()
    if ext == ".ply":
        from ..io.ply_write import read_ply_record
        return read_ply_record(path)
    if ext in (".gltf", ".glb"):
        from ..io.gltf_write import read_gltf_record
        return read_gltf_record(path)
    return None


def bake_file(src, dst, params: BakeParameters, *, fmt: str, layout: str, scene=None) -> FileBake:
    """Bake the local file ``src`` into ``dst`` (atomically) with ``params``.

    glTF to glTF is rewritten per primitive in mesh space; anything else is loaded with the
    normals policy of ``params`` and saved as ``fmt``.

    Raises
    ------
    MeshtoolError
        The file cannot be read, baked or written.
    """
    from ..io import format_of
    from ..loading import load
    src, dst = Path(src), Path(dst)
    in_fmt = format_of(src)
    if in_fmt in GLTF_FORMATS and fmt in GLTF_FORMATS:
        from ..io import gltf_write
        stats, warns = gltf_write.bake_gltf_file(
            src, dst, params, fmt=fmt, layout=layout, scene=scene,
            record_extra={"input": {"name": src.name, **(input_stamp(src) or {})}})
        # a referenced file that is missing (the input's too: warned) was not written
        return FileBake(stats=stats, warnings=tuple(warns),
                        files=(str(dst), *(c for c in companions(dst) if os.path.isfile(c))))
    mesh = load(src, normals=params.normals, crease_angle_deg=params.crease_angle_deg)
    result = bake(mesh, criterion=params.criterion, threshold=params.threshold, scene=scene,
                  normal_bits=params.normal_bits)
    result = replace(result, params=params)
    save(mesh, result, dst, format=fmt, gltf_layout=layout, source=src)
    digest = flags_digest(result.normalize) if fmt == "ply" else None
    return FileBake(stats=result.stats.to_json(), warnings=tuple(result.warnings),
                    files=(str(dst), *(c for c in companions(dst) if os.path.isfile(c))),
                    flags_sha256=digest)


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
