"""The bake of one asset: normals -> criteria -> guard -> flags, including the glTF
per-primitive and per-instance decisions, and writing the result.

Stages (each a function of plain records)::

    mesh = meshtool.load(path)                  # Mesh: file face order, corner normals
    result = bake(mesh, criterion="eta")        # BakeResult: per-face eta, bound, flags
    save(result, "out.ply")                     # PLY / glTF / GLB, atomic; what it dropped
    fb = bake_file(src, dst, params=BakeParameters())   # one file, as a batch runs it

Flags are decided here only (:mod:`meshtool.bake.core`, :mod:`meshtool.bake.instances`);
:mod:`meshtool.io` encodes the per-face arrays it is given.

``meshtool.bake`` is both this package and the public function: once the package is imported,
Python binds the name ``meshtool.bake`` to it, so the package module is callable and calls
:func:`bake` (``meshtool.bake(mesh)`` works either way).
"""

from __future__ import annotations

import sys
import types

from ..io.vertex_split import split_corners
from .core import Criterion, FlagDecision, NormalsMode, bake, decide_flags
from .file import bake_file
from .records import (SCHEMA_VERSION, BakeParameters, BakeResult, BakeStats, FileBake,
                      json_safe, record_stats)
from .save import SaveReport, bake_record, output_format, ply_vertex_properties, save
from .stored import CHUNK_FACES, criteria_from_stored, stored_normals

__all__ = ["bake", "save", "bake_file", "decide_flags", "FlagDecision", "BakeParameters", "BakeResult", "BakeStats",
           "FileBake", "SaveReport", "SCHEMA_VERSION", "stored_normals",
           "criteria_from_stored", "split_corners", "ply_vertex_properties", "bake_record",
           "output_format", "json_safe", "record_stats", "CHUNK_FACES", "Criterion",
           "NormalsMode"]


class _CallableModule(types.ModuleType):
    """This package, callable as :func:`bake` (see the module docstring)."""

    def __call__(self, *args, **kwargs):
        return bake(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
