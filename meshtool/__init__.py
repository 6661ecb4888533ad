"""meshtool: adaptive normal normalization (Romanyuk & Obidnyk, 2012).

Public API (imported lazily, so ``import meshtool`` stays cheap)::

    mesh = meshtool.load(path)                      # Mesh, file face order
    crit = meshtool.face_criteria(mesh.corner_normals)
    result = meshtool.bake(mesh, criterion="eta", threshold=0.005)
    meshtool.save(result, "out.ply")                # what it wrote and what it dropped
    results = meshtool.bake_files(["meshes/"], "out/")
    results = meshtool.bake_files(["s3://lib/"], "s3://baked/", executor=dask_client)
    record = meshtool.verify("out.glb")             # do the flags still hold?
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:   # the public names for type checkers (imported lazily at run time)
    from . import render as render
    from .batch import FileResult as FileResult
    from .batch import bake_files as bake_files
    from .criteria import FaceCriteria as FaceCriteria
    from .criteria import face_criteria as face_criteria
    from .errors import BadFileError as BadFileError
    from .errors import BadMeshError as BadMeshError
    from .errors import BadParameterError as BadParameterError
    from .errors import MeshtoolError as MeshtoolError
    from .errors import ResourceError as ResourceError
    from .errors import UnsupportedFormatError as UnsupportedFormatError
    from .loading import load as load
    from .lod import lod_chain as lod_chain
    from .lod import lod_statistics as lod_statistics
    from .lod import lod_statistics_files as lod_statistics_files
    from .mesh import FaceSource as FaceSource
    from .mesh import Mesh as Mesh
    from .normals import compute_normals as compute_normals
    from .pipeline import BakeResult as BakeResult
    from .pipeline import bake as bake
    from .pipeline import save as save
    from .render import render_image as render_image
    from .report import write_report as write_report
    from .scene import Scene as Scene
    from .scene import load_scene as load_scene
    from .verify import VerifyRecord as VerifyRecord
    from .verify import verify as verify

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
    "bake_files": "meshtool.batch",
    "BakeResult": "meshtool.pipeline",
    "FileResult": "meshtool.batch",
    "Scene": "meshtool.scene",
    "load_scene": "meshtool.scene",
    "lod_chain": "meshtool.lod",
    "lod_statistics": "meshtool.lod",
    "lod_statistics_files": "meshtool.lod",
    "write_report": "meshtool.report",
    "render_image": "meshtool.render",
    "verify": "meshtool.verify",
    "VerifyRecord": "meshtool.verify",
}

#: Subpackages that are public names themselves (``meshtool.render`` is the renderer package;
#: calling it still renders, as the function of that name once did).
_SUBPACKAGES = {"render": "meshtool.render"}

__all__ = sorted([*_LAZY, *_SUBPACKAGES]) + ["__version__"]


def __getattr__(name):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    if name in _SUBPACKAGES:
        return importlib.import_module(_SUBPACKAGES[name])
    raise AttributeError(f"module 'meshtool' has no attribute {name!r}")


def __dir__():
    return __all__
