"""One file in, one output out: :func:`bake_file`, what a batch runs per file."""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

from ..io import read_asset
from ..kernels.prestart import prestart
from ..normals import compute_normals
from ..resolve import ResourcePolicy
from ..resources import check_file_memory
from .core import bake
from .records import BakeParameters, FileBake, json_safe
from .save import _input_stamp, save

__all__ = ["bake_file"]


def bake_file(src, dst, *, params: BakeParameters, fmt: str | None = None,
              layout: str = "split", scene=None, record_extra: dict | None = None,
              asset_root=None, skip_outside_resources: bool = False) -> FileBake:
    """Read ``src``, bake it with ``params`` (and ``scene``), write ``dst``.

    Parameters
    ----------
    src, dst : path
    params : BakeParameters
    fmt : {"ply", "glb", "gltf"}, optional
        Default: from ``dst``'s extension (it must agree with the extension).
    layout : {"split", "portable", "features"}
        glTF outputs.
    scene : meshtool.scene.Scene, optional
        The parsed scene (its hash is ``params.scene``).
    record_extra : dict, optional
        Merged into the output's record; default: the input's name, size and mtime.
    asset_root : path, optional
        The folder the input's resources must lie in (default: the input's folder).
    skip_outside_resources : bool
        A resource outside it is listed in ``dropped`` instead of failing the file.

    Returns
    -------
    FileBake
        ``stats``, ``warnings``, ``dropped``, ``files`` (every file written) and
        ``flags_sha256`` (PLY outputs).

    Raises
    ------
    MeshtoolError
        The input cannot be read or baked, or the output cannot be written (the message
        names the file).
    """
    src = Path(src)
    check_file_memory(src)
    prestart()                          # numba's start overlaps the read (a new process)
    clock = _StageClock()
    resolver = ResourcePolicy(asset_root, skip_outside_resources).resolver(src)
    asset = read_asset(src, resolver=resolver)
    clock.lap("read")
    mesh = compute_normals(asset, normals=params.normals,
                           crease_angle_deg=params.crease_angle_deg).with_stored_normals()
    clock.lap("normals")                # only the float32 normals a bake reads are kept
    result = replace(bake(mesh, criterion=params.criterion, threshold=params.threshold,
                          scene=scene, normal_bits=params.normal_bits, tiers=params.tiers),
                     params=params)
    clock.lap("bake")
    mesh.release_caches()               # the face areas are in the statistics now
    extra = record_extra if record_extra is not None else \
        {"input": {"name": src.name, **(_input_stamp(src) or {})}}
    report = save(result, dst, format=fmt, gltf_layout=layout, source=src,
                  record_extra=extra)
    clock.lap("write")
    warnings = tuple(result.warnings) + tuple(w for w in report.warnings
                                              if w not in result.warnings)
    stats = {**result.stats.to_json(), **{k: v for k, v in (report.stats or {}).items()
                                          if k.startswith("world_")}}
    if asset.instances:
        stats["meshes_transform_warning"] = len(result.meshes_transform_warning)
    stats["stages"] = clock.stages
    return FileBake(stats=json_safe(stats), warnings=warnings, dropped=report.dropped,
                    files=tuple(str(f) for f, _ in report.files),
                    flags_sha256=report.flags_sha256)


class _StageClock:
    """Wall seconds per stage of :func:`bake_file` and the process's peak resident memory at
    the end of each (``ru_maxrss``, bytes; it only grows): ``stats["stages"]`` in
    summary.json (never in an output's record), what ``meshtool bench bake`` prints."""

    def __init__(self):
        self.stages: dict = {}
        self._t = time.perf_counter()

    def lap(self, name: str) -> None:
        t = time.perf_counter()
        self.stages[name] = {"seconds": round(t - self._t, 4), "peak_rss_bytes": _peak_rss()}
        self._t = t


def _peak_rss() -> int | None:
    try:
        import resource
    except ImportError:          # pragma: no cover - not POSIX
        return None
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(kb) * (1 if sys.platform == "darwin" else 1024)
