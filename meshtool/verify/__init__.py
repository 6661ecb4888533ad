"""``meshtool verify``: whether a baked file's skip flags still hold for the normals it holds.

    rec = meshtool.verify("baked/chair.glb")      # VerifyRecord: unsafe, missing, worst_bound
    records = meshtool.verify.verify_files(["baked/"], jobs=2)

- :mod:`.core`: :func:`verify`, :func:`verify_files` (the batch engine), :func:`fix_files`,
  :class:`VerifyRecord`;
- :mod:`.ply`, :mod:`.gltf`, :mod:`.usd`: the readers (plyfile; pygltflib with this package's
  accessor decoding; usd-core), each giving :class:`.parts.Part` records;
- :mod:`.highlight`: the specular check with a scene (``verify(path, scene=...)``);
- :mod:`.usd_fix`: ``--fix`` for OpenUSD files (the flags re-decided, the rest kept).

The package is callable: ``meshtool.verify(path)`` is :func:`verify` whether the name was
reached through ``meshtool``'s lazy API or by importing this package (docs/verify.md).
"""

from __future__ import annotations

import sys
import types

from .core import DEFAULT_CRITERION, DEFAULT_THRESHOLD, VERIFY_EXTENSIONS, VerifyRecord, \
    fix_files, verify, verify_files

__all__ = ["verify", "verify_files", "fix_files", "VerifyRecord", "VERIFY_EXTENSIONS",
           "DEFAULT_THRESHOLD", "DEFAULT_CRITERION"]


class _CallablePackage(types.ModuleType):
    """``meshtool.verify(path)`` works after ``import meshtool.verify`` too."""

    def __call__(self, path, **kwargs):
        return verify(path, **kwargs)


sys.modules[__name__].__class__ = _CallablePackage
