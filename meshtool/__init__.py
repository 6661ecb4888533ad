"""meshtool: adaptive normal normalization (Romanyuk & Obidnyk, 2012).

Public API (imported lazily, so ``import meshtool`` stays cheap)::

    mesh = meshtool.load(path)                      # Mesh, file face order
    crit = meshtool.face_criteria(mesh.corner_normals)
    result = meshtool.bake(mesh, criterion="eta", threshold=0.005)
    meshtool.save(result, "out.ply")                # what it wrote and what it dropped
    results = meshtool.bake_files(["meshes/"], "out/")
    results = meshtool.bake_files(["s3://lib/"], "s3://baked/", executor=dask_client)
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_LAZY = {
    "Mesh": "meshtool.mesh",
    "FaceSource": "meshtool.mesh",
    "MeshtoolError": "meshtool.errors",
    "BadFileError": "meshtool.errors",
    "BadMeshError": "meshtool.errors",
    "BadParameterError": "meshtool.errors",
    "UnsupportedFormatError": "meshtool.errors",
    "ResourceError": "meshtool.errors",
    "face_criteria": "meshtool.criteria",
    "FaceCriteria": "meshtool.criteria",
    "load": "meshtool.loading",
    "Asset": "meshtool.asset",
    "world_view": "meshtool.asset",
    "read_asset": "meshtool.io",
    "bake_file": "meshtool.bake",
    "compute_normals": "meshtool.normals",
    "bake": "meshtool.pipeline",
    "save": "meshtool.pipeline",
    "bake_files": "meshtool.pipeline",
    "BakeResult": "meshtool.pipeline",
    "FileResult": "meshtool.pipeline",
    "Scene": "meshtool.scene",
    "load_scene": "meshtool.scene",
    "lod_chain": "meshtool.lod",
    "lod_statistics": "meshtool.lod",
    "lod_statistics_files": "meshtool.lod",
    "write_report": "meshtool.report",
    "render": "meshtool.render",
}

__all__ = sorted(_LAZY) + ["__version__"]


def __getattr__(name):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'meshtool' has no attribute {name!r}")


def __dir__():
    return __all__
