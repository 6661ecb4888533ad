"""Earlier home of the bake; its names still resolve here.

The single-mesh bake (records, :func:`bake`, :func:`save`, :func:`bake_file`) is
:mod:`meshtool.bake`; the batch of files (``bake_files``, ``FileResult``, ...) is
:mod:`meshtool.batch`::

    mesh = meshtool.load(path)                       # Mesh: file face order, corner normals
    result = bake(mesh, criterion="eta")             # BakeResult: per-face eta, bound, flags
    save(result, "out.ply")                          # PLY / glTF / GLB, atomic

The flags are computed from the normals exactly as they are written (float32), so a reader
that recomputes the criteria from the file's normals gets the same flags (docs/schema.md).
"""

from __future__ import annotations

from .bake import (SCHEMA_VERSION, BakeParameters, BakeResult, BakeStats,
                   Criterion, NormalsMode, bake, bake_file, criteria_from_stored,
                   ply_vertex_properties, save, split_corners, stored_normals)
from .bake.core import _threshold_for
from .bake.records import json_safe as _json_safe
from .bake.save import _input_stamp
from .bake.save import bake_record as _record
from .mesh import Mesh

__all__ = ["bake", "save", "BakeResult", "BakeStats", "BakeParameters", "SCHEMA_VERSION"]

_GLTF_FORMATS = ("gltf", "glb")

# names earlier versions of this module defined (kept importable from here)
_KEPT = (Mesh, Criterion, NormalsMode, bake_file, criteria_from_stored,
         ply_vertex_properties, split_corners, stored_normals, _threshold_for, _json_safe,
         _input_stamp, _record)

#: The batch (inputs, plan, resume, executors, bake_files, summary) moved to meshtool.batch;
#: these names still resolve here, lazily (meshtool.batch imports this module).
_BATCH_NAMES = {"bake_files", "FileResult", "plan_batch", "output_path_for", "write_summary",
                "collect_inputs", "SMALL_FILE_BYTES", "GROUP_BYTES", "GROUP_FILES"}


def __getattr__(name):
    if name in _BATCH_NAMES:
        from . import batch
        return getattr(batch, name)
    raise AttributeError(f"module 'meshtool.pipeline' has no attribute {name!r}")
