"""The report: skip rate against mesh density, as one HTML page and the JSON of its numbers.

    result = write_report(["meshes/"], "out/")     # out/index.html, report.json, img/*.png

Stages: LOD chain and statistics per mesh (:mod:`meshtool.lod`), pictures of the original
level (:mod:`.pictures`), the document (:mod:`.data`), plots drawn from the document
(:mod:`.plots`), the page (:mod:`.html`), the folder with its pictures (:mod:`.folder`),
atomic writes (:mod:`.atomic`).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

__all__ = ["write_report", "ReportResult"]


@dataclass(frozen=True)
class ReportResult:
    """What :func:`write_report` wrote.

    Attributes
    ----------
    html_path, json_path : Path
    document : dict
        The content of ``report.json``.
    pictures : tuple of Path
        The picture files the page links (``out_dir/img/*.png``).
    failures : tuple of (path, reason)
    seconds : dict[str, float]
        Seconds by stage (also in ``document["timings"]``).
    """

    html_path: Path
    json_path: Path
    document: dict = field(repr=False)
    pictures: tuple = ()
    failures: tuple = ()
    seconds: dict = field(default_factory=dict)


def write_report(inputs: Iterable | str | os.PathLike, out_dir, *,
                 ratios: Sequence[float] | None = None, refine: Sequence[int] | None = None,
                 thresholds: Sequence[float] | None = None,
                 criteria: Sequence[str] | None = None, normals: str = "auto",
                 crease_angle_deg: float | str | None = "auto",
                 reference_threshold: float | None = None, pictures: bool = True,
                 render: bool = True, picture_size: tuple[int, int] = (360, 360),
                 max_refined_faces: int | None = None, bench=None, downstream=None,
                 progress=None, jobs: int | None = None, executor=None,
                 tiers=None) -> ReportResult:
    """Write ``out_dir/index.html``, ``out_dir/report.json`` and the pictures of the page
    (``out_dir/img/*.png``, :mod:`.folder`) for meshes (files or folders).

    Parameters
    ----------
    inputs : path or iterable of paths
        Mesh files and folders (searched recursively for :data:`meshtool.io.MESH_EXTENSIONS`).
    out_dir : path
        Created when missing; every file is written atomically, the pictures before the page,
        and pictures of an earlier report that the new page does not link are removed.
    ratios, refine, thresholds, criteria, normals, crease_angle_deg, max_refined_faces
        LOD chain and statistics options (:func:`meshtool.lod.lod_statistics`); None = default.
        ``normals`` and ``crease_angle_deg`` are the normals policy of every command: the
        original level of each mesh is the file as ``meshtool bake`` reads it (its flags are
        the bake's), derived levels get their normals from the same policy.
    reference_threshold : float, optional
        The threshold of the plots, pictures and main tables (default: the middle threshold).
    pictures : bool
        Draw the faces-by-flag picture of each mesh (original level).
    render : bool
        Also add the shading simulator's images when :mod:`meshtool.render` is available.
    picture_size : (W, H) pixels
    bench : path or dict, optional
        The shading benchmark's ``shading.json`` (``meshtool bench shading --out DIR``), or its
        content: the page gets its error-against-time plot and table, ``report.json`` its
        numbers under ``"bench"``.
    downstream : path or dict, optional
        The survival matrix of the inputs (:func:`meshtool.downstream.run_matrix`, or the
        JSON ``scripts/survival.py --json`` writes): the page gets its table (encodings x
        downstream steps, "survived % / unsafe"), ``report.json`` its cells under
        ``"downstream"`` (``meshtool report --downstream`` makes it for the report's files).
    progress : callable, optional
        ``progress(i, n, record)`` after each mesh (see :func:`meshtool.lod.lod_statistics_files`).
    jobs : int, optional
        Worker processes for the meshes (default: the cores; 1 = in this process).
    executor : concurrent.futures.Executor or distributed.Client, optional
        Make each mesh's chain, statistics and pictures there (one task per file); the page
        and JSON are written here.
    tiers : sequence of str, optional
        Normalization classes (as ``bake --tiers``): each level's rates get the class shares
        (``tier_shares``) and the levels table a column of them next to the skip rate.

    Returns
    -------
    ReportResult

    Raises
    ------
    BadParameterError
        An option is invalid. Files that cannot be read do not raise: they are listed as
        failures in the page and the JSON.
    NoInputError
        The inputs hold no mesh file (nothing is written).
    MeshtoolError
        The output folder or files cannot be written (``"PATH: cannot write: reason"``).
    """
    from .. import lod
    from ..errors import BadParameterError, MeshtoolError
    from ..normals import NormalsPolicy
    from . import data, folder, html, plots

    t_start = time.perf_counter()
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    inputs = list(inputs)
    opts = dict(ratios=lod.DEFAULT_RATIOS if ratios is None else tuple(ratios),
                refine=lod.DEFAULT_REFINE if refine is None else tuple(refine),
                thresholds=lod.DEFAULT_THRESHOLDS if thresholds is None else tuple(thresholds),
                criteria=lod.DEFAULT_CRITERIA if criteria is None else tuple(criteria),
                normals=NormalsPolicy(normals, crease_angle_deg),
                max_refined_faces=(lod.DEFAULT_MAX_REFINED_FACES if max_refined_faces is None
                                   else int(max_refined_faces)))
    if tiers is not None:
        from ..kernels.tiers import check_methods
        opts["tiers"] = check_methods(tiers)
    _, _, ts, crits = lod._check_options(opts["ratios"], opts["refine"], opts["thresholds"],
                                         opts["criteria"])
    if not ts:
        raise BadParameterError("at least one threshold is needed")
    if not crits:
        raise BadParameterError("at least one criterion is needed")
    ref_t = float(ts[len(ts) // 2]) if reference_threshold is None else float(reference_threshold)
    if ref_t not in ts:
        raise BadParameterError(
            f"reference_threshold {ref_t:g} is not one of the thresholds "
            + ", ".join(f"{t:g}" for t in ts))

    bench_doc = _read_bench(bench)
    downstream_doc = _read_downstream(downstream)
    timings = {"chains_and_statistics": 0.0, "pictures": 0.0, "render": 0.0}
    renderer = None
    if not render:
        renderer = {"available": False, "note": "renderer pictures disabled"}
    elif not pictures:
        renderer = {"available": False, "note": "pictures disabled"}

    keep = _Pictures(ref_t, picture_size, pictures=pictures, render=render,
                     plot_parameters={"criteria": list(crits), "thresholds": list(ts),
                                      "reference_threshold": ref_t})
    t0 = time.perf_counter()
    records = lod.lod_statistics_files(inputs, keep=keep, progress=progress, jobs=jobs,
                                       executor=executor, **opts)
    pics_meta, pics_png = keep.meta, keep.png
    if renderer is None:
        renderer = keep.renderer
    timings["pictures"], timings["render"] = keep.seconds["pictures"], keep.seconds["render"]
    # in worker processes the pictures' and plots' seconds were spent there, not in this
    # wall time
    in_process = keep.ran_in <= {os.getpid()}
    mesh_plots = keep.seconds.get("plots", 0.0)
    timings["chains_and_statistics"] = max(0.0, time.perf_counter() - t0 - (
        timings["pictures"] + timings["render"] + mesh_plots if in_process else 0.0))
    for stage in ("load", "weld", "simplify", "subdivide", "normals", "criteria", "statistics"):
        timings[f"meshes_{stage}"] = float(sum(r.seconds.get(stage, 0.0) for r in records))

    policy = opts.pop("normals")
    params = dict(opts, thresholds=ts, criteria=crits, reference_threshold=ref_t,
                  reference_criterion="eta", inputs=[str(p) for p in inputs],
                  normals=policy.normals, crease_angle_deg=policy.crease_angle_deg,
                  normals_policy=(policy.describe() + "; the original level of each mesh is "
                                  "the file as meshtool bake reads it, derived levels get "
                                  "their normals from the same policy"))
    t0 = time.perf_counter()
    doc = data.report_document(records, params, pictures=pics_meta,
                               renderer=renderer or {"available": False, "note": "no mesh was read"},
                               timings=timings)
    if bench_doc is not None:
        doc["bench"] = bench_doc
    if downstream_doc is not None:
        doc["downstream"] = downstream_doc
    figures = {"skip": plots.library_skip_figure(doc),
               "false_skip": plots.library_false_skip_figure(doc),
               "conservative": plots.library_conservative_figure(doc)}
    if bench_doc is not None:
        figures["bench_shading"] = plots.bench_shading_figure(bench_doc["shading"])
    images = {}
    for m in doc["meshes"]:
        imgs = dict(pics_png.get(m["path"], {}))
        if "skip" not in imgs:     # made beside the mesh's chain (worker), else here
            imgs["skip"] = plots.mesh_skip_figure(doc, m)
            imgs["dist"] = plots.mesh_distribution_figure(doc, m)
        images[m["id"]] = imgs
    timings["plots"] = time.perf_counter() - t0 + mesh_plots
    out_dir = Path(out_dir)
    t0 = time.perf_counter()
    # the page shows the timings table, so the document's timings are final before rendering
    timings["total_before_write"] = time.perf_counter() - t_start
    doc["timings"] = data.round_times(timings, data.TIME_DECIMALS["timings"])
    figures, images, files = folder.link_pictures(doc, figures, images)
    page = html.render_page(doc, figures, images)
    try:
        written = folder.write_folder(out_dir, doc, page, files)
    except OSError as exc:
        raise MeshtoolError(f"cannot write: {exc.strerror or exc}",
                            exc.filename or out_dir) from exc
    seconds = dict(timings, write=time.perf_counter() - t0)
    failures = tuple((f["path"], f["reason"]) for f in doc["failures"])
    return ReportResult(html_path=written.html_path, json_path=written.json_path, document=doc,
                        pictures=written.pictures, failures=failures, seconds=seconds)


class _Pictures:
    """The report's ``keep``: the flag picture and renderer images of each mesh's original
    level, made where the level's criteria are (in this process, or on an executor's worker,
    whose copy comes back through :meth:`merge`)."""

    def __init__(self, ref_t: float, picture_size, *, pictures: bool, render: bool,
                 plot_parameters: dict | None = None):
        self.ref_t, self.picture_size = ref_t, picture_size
        self.pictures, self.render = pictures, render
        self.plot_parameters = plot_parameters
        self.ran_in: set = set()          # the processes that made pictures
        self.meta: dict = {}
        self.png: dict = {}
        self.seconds = {"pictures": 0.0, "render": 0.0}
        self.renderer = None

    def merge(self, other: "_Pictures") -> None:
        self.meta.update(other.meta)
        for path, imgs in other.png.items():
            self.png.setdefault(path, {}).update(imgs)
        for k, v in other.seconds.items():
            self.seconds[k] = self.seconds.get(k, 0.0) + v
        self.ran_in |= other.ran_in
        self._note_renderer(other.renderer)

    def finish(self, record) -> None:
        """After a mesh's chain: its two plots (skip rate, distributions), drawn where the
        chain was made (a worker), from its record as the document will hold it."""
        if self.plot_parameters is None or record.error:
            return
        self.ran_in.add(os.getpid())
        from . import plots
        t0 = time.perf_counter()
        doc, m = {"parameters": self.plot_parameters}, record.to_dict()
        imgs = self.png.setdefault(record.path, {})
        imgs["skip"] = plots.mesh_skip_figure(doc, m)
        imgs["dist"] = plots.mesh_distribution_figure(doc, m)
        self.seconds["plots"] = self.seconds.get("plots", 0.0) + time.perf_counter() - t0

    def _note_renderer(self, info) -> None:
        if info is not None and (self.renderer is None
                                 or (info["available"] and not self.renderer["available"])):
            self.renderer = {"available": info["available"], "note": info["note"]}

    def __call__(self, level, arrays, path) -> None:
        from .pictures import flag_classes, flag_picture, render_pictures
        if level.kind != "original" or not self.pictures:
            return
        ref_t = self.ref_t
        t0 = time.perf_counter()
        c = arrays["criteria"]
        m = level.mesh
        cls, counts = flag_classes(c.eta, c.bound, m.face_degenerate, ref_t)
        meta = {"flags": {"level": level.name, "faces": m.n_faces, "threshold": ref_t,
                          "criteria": ["eta", "bound"], "counts": counts}}
        imgs = {}
        try:
            png, method = flag_picture(m.vertices, m.faces, cls, size=self.picture_size)
            imgs["flags"] = png
            meta["flags"]["method"] = method
        except Exception as exc:  # noqa: BLE001 - a picture must not lose the report
            meta["flags"]["method"] = None
            meta["flags"]["error"] = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
        t1 = time.perf_counter()
        self.seconds["pictures"] += t1 - t0
        if self.render:
            from ..guard import flags_digest
            # the flags `meshtool bake --threshold ref_t` (no scene) writes for the file
            normalize = arrays.get("normalize", {}).get(("eta", float(ref_t)))
            if normalize is None:
                from ..bake import decide_flags
                normalize = decide_flags(m, c, criterion="eta", threshold=ref_t).normalize
            rimgs, info = render_pictures(m, normalize, size=self.picture_size)
            imgs.update({f"render_{k}": v for k, v in rimgs.items()})
            meta["render"] = {"available": info["available"], "note": info["note"],
                              "criterion": "eta", "threshold": ref_t,
                              "flags_sha256": flags_digest(normalize),
                              "faces_normalize": int(np.count_nonzero(normalize)),
                              "metrics": _same_keys(info.get("metrics", {})),
                              "warnings": list(info.get("warnings", []))}
            self._note_renderer(info)
            self.seconds["render"] += time.perf_counter() - t1
        self.meta[path] = meta
        self.png[path] = imgs


def _read_bench(bench):
    """``{"source": str, "shading": dict}`` from a shading.json path or its content (None: None)."""
    from ..errors import BadParameterError
    if bench is None:
        return None
    bench, source = _json_input(bench, "benchmark")
    ok = (isinstance(bench, dict) and bench.get("benchmark") == "shading"
          and isinstance(bench.get("sets"), list) and bench["sets"]
          and all(isinstance(s, dict) and isinstance(s.get("methods"), dict) for s in bench["sets"]))
    if not ok:
        raise BadParameterError("benchmark is not the output of `meshtool bench shading` "
                                "(shading.json: 'benchmark': 'shading' with its 'sets')", source)
    bench = dict(bench, sets=[dict(x, methods=_same_keys(x["methods"])) for x in bench["sets"]])
    return {"source": source, "shading": bench}


def _json_input(value, what: str):
    """``(content, source path or None)`` of a JSON file given by path, or of its content."""
    import json

    from ..errors import BadFileError
    if not isinstance(value, (str, os.PathLike)):
        return value, None
    source = str(value)
    try:
        return json.loads(Path(value).read_text(encoding="utf-8")), source
    except OSError as exc:
        raise BadFileError(f"cannot read the {what}: {exc.strerror or exc}", source) from exc
    except (UnicodeDecodeError, ValueError) as exc:
        raise BadFileError(f"{what} is not JSON: {exc}", source) from exc


def _read_downstream(matrix):
    """The report's ``"downstream"`` from a survival matrix or its JSON file (None: None):
    rows, steps, the summed table, the cells (without the working folder's paths)."""
    from ..errors import BadParameterError
    if matrix is None:
        return None
    matrix, source = _json_input(matrix, "survival matrix")
    ok = (isinstance(matrix, dict) and isinstance(matrix.get("rows"), list)
          and isinstance(matrix.get("steps"), list) and isinstance(matrix.get("table"), dict)
          and all(isinstance(matrix["table"].get(r), dict)
                  and all(isinstance(matrix["table"][r].get(s), dict) for s in matrix["steps"])
                  for r in matrix["rows"]))
    if not ok:
        raise BadParameterError("not a survival matrix (meshtool.downstream.run_matrix or "
                                "scripts/survival.py --json: rows, steps and table)", source)
    cells = [{k: v for k, v in c.items() if k != "output"} for c in matrix.get("cells", [])]
    return {"source": source, "rows": list(matrix["rows"]), "steps": list(matrix["steps"]),
            "inputs": [str(p) for p in matrix.get("inputs", [])], "table": matrix["table"],
            "cells": cells, "seconds": matrix.get("seconds")}


def _same_keys(records: dict) -> dict:
    """``{name: dict}`` with every key of any record in each (absent ones None), so that a
    table column of them always has a JSON value to point at (e.g. ``skip_rate`` of the
    methods other than adaptive)."""
    keys = list(dict.fromkeys(k for r in records.values() for k in r))
    return {name: {k: r.get(k) for k in keys} for name, r in records.items()}
