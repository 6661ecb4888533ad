"""What ``meshtool info`` reports per file, computed the way the bake computes it.

    summaries = info_files(["meshes/"], threshold=0.005)    # InfoRecord per file

Each file is loaded with the normals policy of every command, its criteria are those of the
normals as a baked file stores them (float32), and its flags are :func:`meshtool.bake`'s own
(``flags`` in the summary: the same faces to normalize, the same digest as the bake's output).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from .errors import MeshtoolError

__all__ = ["mesh_summary", "info_files", "InfoRecord", "QUANTILES", "SUMMARY_CRITERIA"]

#: Quantiles printed for each criterion (over the faces whose value is finite).
QUANTILES = (("min", 0.0), ("p10", 0.1), ("p50", 0.5), ("p90", 0.9), ("p99", 0.99), ("max", 1.0))

#: Criteria summarized, CLI names (see meshtool.criteria.CRITERIA).
SUMMARY_CRITERIA = ("eta", "eta-quadratic", "eta-linear", "bound")


def _num(x):
    x = float(x)
    return x if math.isfinite(x) else None


def mesh_summary(mesh, *, threshold: float = 0.005, criterion: str = "eta") -> dict:
    """Per-file statistics of a loaded :class:`~meshtool.mesh.Mesh` (what ``info`` prints).

    Returns
    -------
    dict
        ``path, format, faces, vertices, normals_source, degenerate_faces, undefined_faces,
        threshold, criteria`` (per criterion: ``quantiles`` over finite values, ``infinite``
        count, ``skip_faces``, ``skip_rate`` by count and ``skip_rate_area`` by area, with
        the bake's rule), ``flags`` (the bake's flags at ``criterion`` and ``threshold``:
        ``criterion``, ``faces_normalize``, ``sha256``), ``warnings``; for a glTF whose meshes
        are placed more than once, ``faces_mesh_space`` (= ``faces``: each primitive once, what
        ``bake`` counts) and ``faces_world_instances`` (every instance).
    """
    from .guard import flags_digest
    from .bake import decide_flags
    from .guard import check_threshold
    from .kernels.criteria import undefined_faces
    from .lod import stored_criteria
    from .pipeline import bake

    threshold = check_threshold(threshold)
    crit = stored_criteria(mesh, SUMMARY_CRITERIA)
    area = mesh.face_areas()
    total_area = float(area.sum())
    degenerate = np.asarray(mesh.face_degenerate, dtype=bool)
    result = bake(mesh, criterion=criterion, threshold=threshold)
    out = {
        "path": mesh.path, "format": mesh.format, "faces": mesh.n_faces,
        "vertices": mesh.n_vertices, "normals_source": mesh.normals_source,
        "degenerate_faces": int(degenerate.sum()),
        "undefined_faces": int(undefined_faces(mesh.corner_normals).sum()),
        "threshold": float(threshold), "criteria": {},
        "flags": {"criterion": criterion,
                  "faces_normalize": int(np.count_nonzero(result.normalize)),
                  "sha256": flags_digest(result.normalize)},
        "warnings": list(mesh.warnings),
    }
    placed = _world_faces(mesh)
    if placed is not None and placed != mesh.n_faces:
        out["faces_world_instances"] = placed
        out["faces_mesh_space"] = mesh.n_faces
    n = mesh.n_faces
    for name in SUMMARY_CRITERIA:
        v = crit.get(name)
        fin = v[np.isfinite(v)]
        q = ({k: _num(np.quantile(fin, p)) for k, p in QUANTILES} if len(fin)
             else {k: None for k, _ in QUANTILES})
        ok = ~decide_flags(mesh, crit, criterion=name, threshold=threshold).normalize
        out["criteria"][name] = {
            "quantiles": q, "infinite": int(np.isinf(v).sum()),
            "skip_faces": int(ok.sum()),
            "skip_rate": _num(ok.sum() / n) if n else None,
            "skip_rate_area": (_num(np.add.reduce(area, where=ok) / total_area)
                               if total_area > 0 else None),
        }
    return out


def _world_faces(mesh) -> int | None:
    """Faces of a glTF counted per node instance (its world expansion), where the loaded mesh
    lists each primitive once (mesh space, what ``bake`` counts); None for other formats."""
    asset = getattr(mesh, "asset", None)
    if asset is None or not asset.instances:
        return None
    per_mesh = np.bincount(np.asarray(mesh.face_source.face_mesh),
                           minlength=max(i.mesh for i in asset.instances) + 1)
    return int(sum(per_mesh[i.mesh] for i in asset.instances))


@dataclass(frozen=True)
class InfoRecord:
    """One file of ``info``: its summary, or the reason it failed."""

    path: str
    summary: dict | None = None
    error: str | None = None
    warnings: tuple = ()


def _info_one(args) -> InfoRecord:
    """One file on the batch engine: ``(InputFile, policy, threshold, criterion, remote)``."""
    item, policy, threshold, criterion, remote = args
    path = item.path
    if item.error is not None:
        return InfoRecord(path, error=item.error)
    if remote and not os.path.lexists(path):
        from .executors import worker_name
        return InfoRecord(path, error=f"{path}: no such file on {worker_name()}")
    try:
        mesh = policy.load(path)
        s = mesh_summary(mesh, threshold=threshold, criterion=criterion)
    except MeshtoolError as exc:
        return InfoRecord(path, error=str(exc if exc.path else exc.with_path(path)))
    except MemoryError:
        return InfoRecord(path, error=f"{path}: out of memory")
    except Exception as exc:  # noqa: BLE001 - a bug, not bad data: still one line
        return InfoRecord(path, error=f"{path}: internal error: {type(exc).__name__}: "
                                      f"{' '.join(str(exc).split())}")
    s["path"] = str(path)
    return InfoRecord(path, summary=s, warnings=tuple(s["warnings"]))


def _input_bytes(args):
    from .batch import input_bytes
    return input_bytes(args[0].path)


def info_files(inputs, *, threshold: float = 0.005, criterion: str = "eta", normals="auto",
               crease_angle_deg="auto", jobs: int | None = None, executor=None,
               progress=None) -> list[InfoRecord]:
    """:func:`mesh_summary` of files and folders on the batch engine, in input order.

    Raises
    ------
    BadParameterError
        Invalid options (checked before any file is read).
    NoInputError
        The inputs hold no mesh file.
    """
    from .batch import expand_inputs, run_files
    from .criteria import CRITERIA
    from .errors import BadParameterError
    from .guard import check_threshold
    from .normals import NormalsPolicy
    threshold = check_threshold(threshold)
    if criterion not in CRITERIA:
        raise BadParameterError(f"unknown criterion {criterion!r}; choose from {', '.join(CRITERIA)}")
    policy = NormalsPolicy(normals, crease_angle_deg)
    found = expand_inputs(inputs)
    found.check_not_empty()
    remote = executor is not None
    items = [(f, policy, threshold, criterion, remote) for f in found.files]

    def failed(item, reason):
        return InfoRecord(item[0].path, error=f"{item[0].path}: task failed on every try: {reason}")

    return run_files(_info_one, items, jobs=jobs, executor=executor, progress=progress,
                     failed=failed, size_of=_input_bytes, key_prefix="meshtool-info",
                     preload=["meshtool.info", "meshtool.lod", "meshtool.pipeline",
                              "meshtool.loading"])
