"""``meshtool verify``: are a baked file's skip flags still true for the normals it holds now?

    rec = meshtool.verify("baked/chair.glb")            # VerifyRecord
    rec.unsafe, rec.missing, rec.worst_bound, rec.geometry_changed
    records = verify_files(["baked/"], jobs=2)          # the batch engine

For every face flagged skip, the criterion (default the exact bound, PAPER.md weakness 3) is
recomputed from the normals exactly as a renderer reads them: dequantized, not made unit
(:func:`meshtool.kernels.bake_stats.face_eta_bound_stored`, the bake's own kernel). A skip face
whose value exceeds the threshold (or is undefined, or lies under a transform that is not a
rotation times a uniform scale) is unsafe; a face without a flag is missing.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..errors import BadFileError, BadParameterError, MeshtoolError

__all__ = ["VerifyRecord", "verify", "verify_files", "fix_files", "VERIFY_EXTENSIONS",
           "DEFAULT_THRESHOLD", "DEFAULT_CRITERION"]

#: What verify reads: meshtool's outputs (PLY, glTF, GLB) and OpenUSD.
VERIFY_EXTENSIONS = (".ply", ".gltf", ".glb", ".usd", ".usda", ".usdc", ".usdz")
#: The threshold when neither the option nor the file's record gives one.
DEFAULT_THRESHOLD = 0.005
#: The criterion checked by default: the exact worst diffuse error of skipping.
DEFAULT_CRITERION = "bound"


@dataclass(frozen=True)
class VerifyRecord:
    """The verdict on one file (a failed file is data: ``error`` says why).

    Attributes
    ----------
    path : str
    format : str
        ``ply``, ``gltf``, ``glb``, ``usd``, ...
    layouts : tuple of str
        Where the flags came from (``ply``, ``split``, ``portable``, ``features``,
        ``material``, ``usd primvar``, ``usd subsets``; ``none`` for faces without flags).
    faces : int
        Faces of the file (glTF: every triangle primitive once, in mesh space, as the bake
        counts them).
    flagged, faces_skip, faces_normalize : int
        Faces with a flag; of them flagged skip, flagged normalize.
    unsafe : int
        Skip faces whose criterion exceeds the threshold, is undefined, or whose mesh is
        placed under a transform that is not a rotation times a uniform scale; in a file
        with classes also the faces whose class's proven error (of the recomputed bound)
        exceeds the threshold (each face counted once).
    unsafe_transform : int
        Of ``unsafe``, those under such a transform.
    unsafe_specular : int
        Of ``unsafe``, those within the diffuse threshold on which, with a scene (the
        ``scene`` option), a highlight is possible and the specular error exceeds the scene's
        budget (:mod:`.highlight`, the bake's guard).
    missing : int
        Faces without a flag (``faces - flagged``).
    worst_bound : float or None
        The largest criterion value over the skip faces (None without skip faces; +inf when
        a skip face is undefined).
    threshold : float
    threshold_source : str
        ``option``, ``record`` (the bake's) or ``default`` (0.005).
    criterion : str
    geometry_changed : bool or None
        The positions or normals differ from the checksum the bake recorded (None: the file
        has no checksum).
    has_record : bool
        The file holds meshtool's bake record.
    scene : str or None
        The content hash of the scene the specular check used (None: no scene given).
    faces_tier : dict or None
        ``{method: faces}`` of a file with classes (issue 16; PLY ``tier``, split glTF
        ``extras.meshtool.tier``, the ``meshtool_tier`` feature IDs, portable ``_TIER``,
        USD ``meshtool:tier``), by cost; None without classes.
    unsafe_tier : dict or None
        ``{method: faces}`` whose recomputed bound gives that method a proven error above
        the threshold (``exact`` never; every other class under a non-similarity transform).
    error : str or None
        ``"PATH: reason"`` when the file could not be verified.
    warnings : tuple of str
    seconds : float
    """

    path: str
    format: str = ""
    layouts: tuple = ()
    faces: int = 0
    flagged: int = 0
    faces_skip: int = 0
    faces_normalize: int = 0
    unsafe: int = 0
    unsafe_transform: int = 0
    unsafe_specular: int = 0
    missing: int = 0
    worst_bound: float | None = None
    threshold: float | None = None
    threshold_source: str = ""
    criterion: str = DEFAULT_CRITERION
    geometry_changed: bool | None = None
    has_record: bool = False
    scene: str | None = None
    error: str | None = None
    warnings: tuple = ()
    seconds: float = 0.0
    faces_tier: dict | None = None
    unsafe_tier: dict | None = None
    record: dict | None = field(default=None, repr=False, compare=False)

    @property
    def safe(self) -> bool:
        """No error, no unsafe face, no face without a flag."""
        return self.error is None and self.unsafe == 0 and self.missing == 0

    def to_json(self) -> dict:
        d = asdict(self)
        d.pop("record")
        d["layouts"] = list(self.layouts)
        d["warnings"] = list(self.warnings)
        d["safe"] = self.safe
        wb = self.worst_bound
        d["worst_bound"] = wb if wb is None or math.isfinite(wb) else None
        d["worst_bound_undefined"] = wb is not None and not math.isfinite(wb)
        return d


def _read(path: str):
    """(parts, record, geometry_changed or "compute") of a file, by its extension."""
    ext = os.path.splitext(path)[1].lower()
    if ext not in VERIFY_EXTENSIONS:
        raise BadFileError(f"not a baked file meshtool verifies (extension {ext or '(none)'!r}; "
                           f"reads {', '.join(VERIFY_EXTENSIONS)})", path)
    if not os.path.isfile(path):
        raise BadFileError("no such file" if not os.path.exists(path) else "not a file", path)
    if ext == ".ply":
        from .ply import read_ply_parts
        parts, rec = read_ply_parts(path)
        return parts, rec, "compute"
    if ext in (".gltf", ".glb"):
        from .gltf import read_gltf_parts
        parts, rec = read_gltf_parts(path)
        return parts, rec, "compute"
    from .usd import read_usd_parts
    return read_usd_parts(path)


def _checksum_changed(parts, record) -> bool | None:
    want = (record or {}).get("checksum")
    if not isinstance(want, str):
        return None
    from ..io.checksum import parts_checksum
    got = parts_checksum((p.tri_vertices, p.positions, p.normals if p.tri_normals is
                          p.tri_vertices else None,
                          None if p.tri_normals is p.tri_vertices else p.normals[p.tri_normals])
                         for p in parts)
    return got != want


def _face_values(part, faces, criterion: str, excess: bool = False):
    """(n,) criterion value of the faces ``faces`` of ``part`` (max over each face's
    triangles; +inf for a face without one or undefined), and with ``excess`` the (n,) excess
    ``max |N_i| - 1`` over its corners too."""
    faces = np.asarray(faces, dtype=np.int64)
    if not len(faces):
        return (np.zeros(0), np.zeros(0)) if excess else np.zeros(0)
    if part.tri_face is None:
        tri = faces
        owner = np.arange(len(faces))
    else:
        pos = np.full(part.n_faces, -1, dtype=np.int64)
        pos[faces] = np.arange(len(faces))
        owner_all = pos[part.tri_face]
        tri = np.flatnonzero(owner_all >= 0)
        owner = owner_all[tri]
    idx = part.tri_normals[tri]
    if criterion == "bound":
        from ..kernels.bake_stats import face_eta_bound_stored
        v = face_eta_bound_stored(idx, part.normals)[1]
    else:
        from ..criteria import face_criteria
        v = np.asarray(face_criteria(part.normals[idx].astype(np.float64)).get(criterion),
                       dtype=np.float64)
    out = _owner_max(owner, v, len(faces))
    if not excess:
        return out
    with np.errstate(all="ignore"):
        ex = np.linalg.norm(part.normals[idx].astype(np.float64), axis=-1).max(axis=1) - 1
    return out, _owner_max(owner, ex, len(faces))


def _owner_max(owner, v, n) -> np.ndarray:
    out = np.full(n, -np.inf)
    np.maximum.at(out, owner, v)
    out[out == -np.inf] = np.inf             # a face with no triangle: undefined
    return np.where(np.isnan(out), np.inf, out)


def _skip_values(part, criterion: str) -> np.ndarray:
    """(F_skip,) criterion value of each skip face of ``part`` (max over its triangles)."""
    return _face_values(part, np.flatnonzero(part.flags == 0), criterion)


def _tier_unsafe(part, t: float, counts: dict, unsafe: dict) -> np.ndarray:
    """Faces of ``part`` whose class's proven error (:func:`meshtool.kernels.tiers.method_error`
    of the face's recomputed bound and excess) exceeds ``t`` (every class but ``exact``
    under a transform that is not a similarity); per-method face and unsafe counts are added
    to ``counts`` and ``unsafe``. (F,) bool."""
    from ..kernels.tiers import method_error
    bad = np.zeros(part.n_faces, dtype=bool)
    for k, name in enumerate(part.tier_names):
        sel = np.flatnonzero(part.tiers == k)
        counts[name] = counts.get(name, 0) + len(sel)
        if not len(sel) or name == "exact":
            unsafe.setdefault(name, 0)
            continue
        if not part.transform_ok:
            over = np.ones(len(sel), dtype=bool)
        else:
            bound, ex = _face_values(part, sel, "bound", excess=True)
            with np.errstate(all="ignore"):
                err = method_error(name, bound, np.minimum(np.maximum(ex, 0), bound))
            over = ~(err <= t)
        bad[sel[over]] = True
        unsafe[name] = unsafe.get(name, 0) + int(np.count_nonzero(over))
    return bad


def _threshold(threshold, record) -> tuple[float, str]:
    from ..guard import check_threshold
    if threshold is not None:
        return check_threshold(threshold), "option"
    t = ((record or {}).get("parameters") or {}).get("threshold")
    try:
        return check_threshold(t), "record"
    except (BadParameterError, TypeError):
        return DEFAULT_THRESHOLD, "default"


def verify(path, *, threshold: float | None = None,
           criterion: str = DEFAULT_CRITERION, scene=None) -> VerifyRecord:
    """Verify the skip flags of one baked file against the normals it holds.

    Parameters
    ----------
    path : str or PathLike
        PLY, glTF/GLB (split, portable or feature-ID layout) or OpenUSD, as meshtool wrote it
        or as any tool left it since.
    threshold : float, optional
        Default: the threshold in the file's bake record, else 0.005.
    criterion : {"bound", "eta", "eta-quadratic", "eta-linear"}
        What a skip face's value is (default the exact worst relative diffuse error).
    scene : Scene, path or dict, optional
        Also count the skip faces the bake's specular guard vetoes under this scene
        (``unsafe_specular``). Without it, a file baked with a scene gets a warning.

    Returns
    -------
    VerifyRecord
        ``safe`` when no skip face is unsafe and every face has a flag.

    Raises
    ------
    BadParameterError
        A bad threshold or criterion.
    BadFileError
        Not a mesh, no normals, no flags at all (``"PATH: reason"``).
    """
    from ..criteria import CRITERIA
    if criterion not in CRITERIA:
        raise BadParameterError(f"unknown criterion {criterion!r}; choose from "
                                f"{', '.join(CRITERIA)}")
    if threshold is not None:
        from ..guard import check_threshold
        threshold = check_threshold(threshold)
    t0 = time.perf_counter()
    p = os.fspath(path)
    parts, record, changed = _read(p)
    faces = sum(part.n_faces for part in parts)
    if faces == 0:
        raise BadFileError("not a mesh: no triangle faces", p)
    for part in parts:
        if part.normals is None and (part.flags == 0).any():
            raise BadFileError(f"{part.name} has skip flags but no normals", p)
    flagged = sum(int(np.count_nonzero(part.flags >= 0)) for part in parts)
    if flagged == 0:
        raise BadFileError(f"no normalize flags in its {faces:,} faces (not baked, or a tool "
                           "dropped them: gltfpack needs -ke, see docs/verify.md)", p)
    t, t_source = _threshold(threshold, record)
    if changed == "compute":
        changed = _checksum_changed(parts, record)
    from .highlight import scene_for, specular_unsafe_faces
    sc, warnings = scene_for(scene, record)
    skip = unsafe = unsafe_t = unsafe_s = 0
    worst = None
    tier_counts: dict = {}
    tier_unsafe: dict = {}
    for part in parts:
        values = _skip_values(part, criterion)
        skip += len(values)
        bad = np.zeros(part.n_faces, dtype=bool)
        if len(values):
            worst = max(worst if worst is not None else -np.inf, float(values.max()))
            skip_faces = np.flatnonzero(part.flags == 0)
            if not part.transform_ok:
                bad[skip_faces] = True
            else:
                bad[skip_faces[~(values <= t)]] = True
        if part.tiers is not None:       # a face is unsafe by its flag or by its class
            bad |= _tier_unsafe(part, t, tier_counts, tier_unsafe)
        unsafe += int(np.count_nonzero(bad))
        if not part.transform_ok:
            unsafe_t += int(np.count_nonzero(bad))
        elif sc is not None and len(values):
            # within the diffuse threshold, under a possible highlight over the budget
            spec = np.zeros(part.n_faces, dtype=bool)
            spec[skip_faces] = specular_unsafe_faces(part, sc, p)[skip_faces] & (values <= t)
            n_spec = int(np.count_nonzero(spec & ~bad))     # each face counted once
            unsafe_s += n_spec
            unsafe += n_spec
    ext = os.path.splitext(p)[1].lower()[1:]
    return VerifyRecord(
        path=p, format=ext, layouts=tuple(dict.fromkeys(part.source for part in parts)),
        faces=faces, flagged=flagged, faces_skip=skip, faces_normalize=flagged - skip,
        unsafe=unsafe, unsafe_transform=unsafe_t, unsafe_specular=unsafe_s,
        missing=faces - flagged, worst_bound=worst,
        threshold=t, threshold_source=t_source, criterion=criterion,
        geometry_changed=changed, has_record=record is not None,
        scene=None if sc is None else sc.source_hash, warnings=warnings,
        seconds=time.perf_counter() - t0, record=record,
        faces_tier=_in_cost_order(tier_counts) if tier_counts else None,
        unsafe_tier=_in_cost_order(tier_unsafe) if tier_counts else None)


def _in_cost_order(counts: dict) -> dict:
    from ..kernels.tiers import METHODS
    return {m: counts[m] for m in sorted(counts, key=lambda m: METHODS[m].cost)}


def _verify_one(args) -> VerifyRecord:
    """One file on the batch engine: ``(InputFile, threshold, criterion, scene)``."""
    item, threshold, criterion, scene = args
    if item.error is not None:
        return VerifyRecord(path=item.path, error=item.error)
    try:
        return verify(item.path, threshold=threshold, criterion=criterion, scene=scene)
    except MeshtoolError as exc:
        return VerifyRecord(path=item.path, error=str(exc if exc.path else exc.with_path(item.path)))
    except MemoryError:
        return VerifyRecord(path=item.path, error=f"{item.path}: out of memory")
    except Exception as exc:  # noqa: BLE001 - a bug, not bad data: still one line
        return VerifyRecord(path=item.path, error=f"{item.path}: internal error: "
                                                  f"{type(exc).__name__}: "
                                                  f"{' '.join(str(exc).split())}")


def _size(args):
    from ..batch import input_bytes
    return input_bytes(args[0].path)


def verify_files(inputs, *, threshold: float | None = None,
                 criterion: str = DEFAULT_CRITERION, jobs: int | None = None, executor=None,
                 progress=None, scene=None) -> list[VerifyRecord]:
    """:func:`verify` over files and folders (searched for :data:`VERIFY_EXTENSIONS`) on the
    batch engine; records in input order, a bad file as a record with ``error``.

    Raises
    ------
    BadParameterError
        A bad threshold or criterion (before any file is read).
    NoInputError
        The inputs hold no file to verify.
    """
    from ..batch import expand_inputs, run_files
    from ..criteria import CRITERIA
    from ..guard import check_threshold
    if criterion not in CRITERIA:
        raise BadParameterError(f"unknown criterion {criterion!r}; choose from "
                                f"{', '.join(CRITERIA)}")
    if threshold is not None:
        threshold = check_threshold(threshold)
    found = expand_inputs(inputs, extensions=VERIFY_EXTENSIONS)
    found.check_not_empty()
    if scene is not None:                  # read once, here: a bad scene is a usage error
        from ..scene import as_scene
        scene = as_scene(scene)
    items = [(f, threshold, criterion, scene) for f in found.files]

    def failed(item, reason):
        return VerifyRecord(path=item[0].path,
                            error=f"{item[0].path}: task failed on every try: {reason}")

    return run_files(_verify_one, items, jobs=jobs, executor=executor, progress=progress,
                     failed=failed, size_of=_size, key_prefix="meshtool-verify",
                     preload=["meshtool.verify", "meshtool.kernels.bake_stats"])


def fix_files(records, outdir, *, jobs: int | None = None, executor=None, progress=None,
              threshold: float | None = None, scene=None) -> list:
    """Re-bake the files of ``records`` that are not safe into ``outdir`` (the normal bake,
    :func:`meshtool.bake_files`: everything in the file kept), with the parameters of each
    file's record (criterion, threshold, normals, crease angle, normal bits; the defaults
    where it has none; ``threshold`` overrides), and the specular guard's ``scene`` if given.

    Returns
    -------
    list of FileResult
        One per file re-baked. OpenUSD files are re-baked in place of their flags
        (:func:`.usd_fix.fix_usd`: same name and encoding, everything else kept).
    """
    from ..batch import bake_files, write_summary
    todo = [r for r in records if not r.safe]
    groups: dict = {}
    results: list = []
    for r in todo:
        if Path(r.path).suffix.lower() in (".usd", ".usda", ".usdc", ".usdz"):
            from .usd_fix import fix_usd       # usd-core: only when a USD file is fixed
            res = fix_usd(r.path, Path(outdir) / Path(r.path).name, threshold=threshold,
                          scene=scene)
            results.append(res)
            if progress:
                progress(res)
            continue
        prm = dict(((r.record or {}).get("parameters") or {}))
        key = (prm.get("criterion", "eta"),
               threshold if threshold is not None else prm.get("threshold"),
               prm.get("normals", "auto"), prm.get("crease_angle_deg", "auto"),
               prm.get("normal_bits"), (r.record or {}).get("layout", "split"),
               tuple(prm["tiers"]) if isinstance(prm.get("tiers"), list) else None)
        groups.setdefault(key, []).append(r.path)
    for (crit, t, normals, crease, bits, layout, tiers), paths in groups.items():
        results.extend(bake_files(
            paths, outdir, criterion=crit, threshold=t, normals=normals,
            crease_angle_deg=crease,
            gltf_layout=layout if layout in ("split", "portable") else "split",
            jobs=jobs, executor=executor, overwrite=True, summary=False, progress=progress,
            normal_bits=bits, scene=scene, tiers=tiers))
    if results:
        write_summary(results, outdir)
    return results
