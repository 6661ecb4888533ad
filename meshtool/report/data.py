"""The report's numbers: JSON documents built from :class:`~meshtool.lod.MeshStatistics`.

Everything the page shows (tables, plots, captions) is read from the document built here, so
``report.json`` holds every number of ``index.html``.
"""

from __future__ import annotations

import datetime as _dt
import os
from typing import Sequence

import numpy as np

from ..lod import _jsonable

__all__ = ["lod_document", "report_document", "aggregate_bins", "hoist_histogram_edges",
           "histogram_edges", "round_times", "LOD_SCHEMA", "REPORT_SCHEMA"]

LOD_SCHEMA = "meshtool-lod/1"
REPORT_SCHEMA = "meshtool-report/2"

#: Face-count bins of the library aggregate: half decades (edges 10^(k/2)).
AGG_BIN_EDGES = tuple(float(10.0 ** (k / 2)) for k in range(0, 19))

#: Decimals kept of measured times: seconds to the microsecond, milliseconds to the
#: microsecond (the digits below are the clock's noise, not the run's).
TIME_DECIMALS = {"seconds": 6, "timings": 6, "ms": 3}


def _version() -> str:
    from .. import __version__
    return __version__


def lod_document(records: Sequence, parameters: dict) -> dict:
    """What ``meshtool lod --json`` writes: parameters and one entry per mesh (failures too)."""
    return {"schema": LOD_SCHEMA, "meshtool_version": _version(),
            "parameters": _jsonable(dict(parameters)),
            "meshes": [r.to_dict() for r in records]}


def _rate(level: dict, criterion: str, threshold: float):
    for i, r in enumerate(level["rates"]):
        if r["criterion"] == criterion and r["threshold"] == threshold:
            return i, r
    return None, None


def aggregate_bins(meshes: list[dict], criteria, thresholds) -> list[dict]:
    """Pool the levels of every mesh into half-decade face-count bins.

    Returns
    -------
    list of dict
        One per non-empty bin: ``faces_lo``, ``faces_hi`` (bin edges), ``faces_geomean``
        (geometric mean face count of its levels), ``levels``, ``faces_total`` and ``rates``:
        ``{criterion: {threshold (str): {"skip_rate", "skip_area_rate", "false_skip_rate"}}}``,
        pooled (total skipping faces over total faces; area over area).
    """
    edges = np.asarray(AGG_BIN_EDGES)
    bins = {}
    for m in meshes:
        for lv in m["levels"]:
            k = int(np.searchsorted(edges, lv["faces"], side="right") - 1)
            bins.setdefault(k, []).append(lv)
    out = []
    for k in sorted(bins):
        lvs = bins[k]
        faces = np.array([lv["faces"] for lv in lvs], dtype=np.float64)
        area = np.array([lv["area"] for lv in lvs], dtype=np.float64)
        rates = {}
        for c in criteria:
            rates[c] = {}
            for t in thresholds:
                skip = false = 0
                skip_area = 0.0
                for lv in lvs:
                    _, r = _rate(lv, c, t)
                    skip += r["skip_count"]
                    false += r["false_skip_count"]
                    if r["skip_area_rate"] is not None:
                        skip_area += r["skip_area_rate"] * lv["area"]
                rates[c][repr(float(t))] = {
                    "skip_rate": skip / faces.sum(),
                    "skip_area_rate": skip_area / area.sum() if area.sum() > 0 else None,
                    "false_skip_rate": false / faces.sum()}
        out.append({"faces_lo": float(edges[k]),
                    "faces_hi": float(edges[k + 1]) if k + 1 < len(edges) else None,
                    "faces_geomean": float(np.exp(np.log(faces).mean())),
                    "levels": len(lvs), "faces_total": int(faces.sum()), "rates": rates})
    return out


def hoist_histogram_edges(meshes: list[dict]) -> dict:
    """Take the histogram edges out of the levels' distributions where every level has the
    same ones (:mod:`meshtool.lod` bins every level on the same fixed edges).

    Returns
    -------
    dict
        ``{distribution key: edges}`` of the hoisted edges, removed from every level; a key
        whose edges differ between levels keeps them in each level.
    """
    shared: dict = {}
    for m in meshes:
        for lv in m["levels"]:
            for key, d in lv["distributions"].items():
                e = d.get("edges")
                if key not in shared:
                    shared[key] = e
                elif shared[key] != e:
                    shared[key] = None
    hoisted = {k: e for k, e in shared.items() if e is not None}
    for m in meshes:
        for lv in m["levels"]:
            for key in hoisted:
                lv["distributions"][key].pop("edges", None)
    return hoisted


def histogram_edges(doc: dict, distribution: dict, key: str) -> list:
    """The edges of a level's distribution ``key``: its own, else the library's hoisted ones."""
    if "edges" in distribution:
        return distribution["edges"]
    return doc["library"]["histogram_edges"][key]


def round_times(obj, decimals: int | None = None):
    """A copy of ``obj`` with its floats under the keys of :data:`TIME_DECIMALS` (at any depth)
    rounded to those decimals; ``decimals``: round every float of ``obj`` (a timings dict)."""
    if isinstance(obj, dict):
        return {k: round_times(v, TIME_DECIMALS.get(k, decimals)) for k, v in obj.items()}
    if isinstance(obj, list):
        return [round_times(v, decimals) for v in obj]
    if isinstance(obj, float) and decimals is not None:
        return round(obj, decimals)
    return obj


def _summary(m: dict, criteria, ref_t) -> dict:
    """The library-table row of one mesh (its original level)."""
    orig = next((lv for lv in m["levels"] if lv["kind"] == "original"), None)
    if orig is None:
        return {}
    skip, false = {}, {}
    for c in criteria:
        _, r = _rate(orig, c, ref_t)
        skip[c] = r["skip_rate"]
        false[c] = r["false_skip_rate"]
    densest = m["levels"][-1]
    dense_skip = {c: _rate(densest, c, ref_t)[1]["skip_rate"] for c in criteria}
    return {"faces": orig["faces"], "vertices": orig["vertices"], "levels": len(m["levels"]),
            "angle_median_deg": orig["angle_median_deg"],
            "eta_median": orig["distributions"]["eta"]["quantiles"]["p50"],
            "bound_over_eta_median": orig["distributions"]["bound_over_eta"]["quantiles"]["p50"],
            "skip_rate": skip, "false_skip_rate": false,
            "densest_faces": densest["faces"], "densest_skip_rate": dense_skip,
            "seconds": float(sum(m["seconds"].values()))}


def _display_names(paths) -> dict:
    """Per path, its name in the page: the path relative to the common folder of all meshes
    (the file name alone for a single mesh)."""
    if not paths:
        return {}
    if len(paths) == 1:
        return {paths[0]: os.path.basename(paths[0])}
    absolute = [os.path.abspath(p) for p in paths]
    try:
        root = os.path.commonpath([os.path.dirname(a) for a in absolute])
    except ValueError:  # different drives
        return {p: p for p in paths}
    return {p: os.path.relpath(a, root) for p, a in zip(paths, absolute)}


def _library(meshes, criteria, thresholds, ref_t) -> dict:
    """The pooled aggregate and its headline: the sparsest and the densest bin compared."""
    agg = aggregate_bins(meshes, criteria, thresholds)
    out = {"bin_edges": list(AGG_BIN_EDGES), "aggregate": agg, "headline": None}
    if len(agg) >= 2:
        tk = repr(float(ref_t))
        out["headline"] = {
            "threshold": ref_t,
            "sparsest": {"faces_lo": agg[0]["faces_lo"], "faces_hi": agg[0]["faces_hi"],
                         "levels": agg[0]["levels"]},
            "densest": {"faces_lo": agg[-1]["faces_lo"], "faces_hi": agg[-1]["faces_hi"],
                        "levels": agg[-1]["levels"]},
            "skip_rate": {c: {"sparsest": agg[0]["rates"][c][tk]["skip_rate"],
                              "densest": agg[-1]["rates"][c][tk]["skip_rate"]}
                          for c in criteria}}
    return out


def report_document(records: Sequence, parameters: dict, *, pictures: dict | None = None,
                    renderer: dict | None = None, timings: dict | None = None) -> dict:
    """The content of ``report.json``.

    Parameters
    ----------
    records : sequence of MeshStatistics
    parameters : dict
        Options of the run; must hold ``thresholds``, ``criteria``, ``reference_threshold``
        and ``reference_criterion``.
    pictures : dict, optional
        Per mesh path, the metadata of its pictures (numbers shown in captions).
    renderer : dict, optional
        ``{"available": bool, "note": str}``.
    timings : dict, optional
        Seconds by report stage.
    """
    params = _jsonable(dict(parameters))
    criteria = params["criteria"]
    thresholds = params["thresholds"]
    ref_t = params["reference_threshold"]
    pictures = pictures or {}
    names = _display_names([r.path for r in records if not r.error and r.path])
    meshes, failures = [], []
    for r in records:
        if r.error:
            failures.append({"path": r.path, "reason": r.error})
            continue
        d = r.to_dict()
        d["id"] = f"m{len(meshes)}"
        d["name"] = names.get(r.path, d["id"])
        d["pictures"] = _jsonable(pictures.get(r.path, {}))
        meshes.append(d)
    meshes = round_times(meshes)
    for d in meshes:
        d["summary"] = round_times(_summary(d, criteria, ref_t))
    library = _library(meshes, criteria, thresholds, ref_t)
    library["histogram_edges"] = hoist_histogram_edges(meshes)
    return {
        "schema": REPORT_SCHEMA, "meshtool_version": _version(),
        "created_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "parameters": params,
        "meshes": meshes, "failures": failures,
        "library": library,
        "renderer": _jsonable(renderer or {"available": False, "note": ""}),
        "timings": round_times(_jsonable(timings or {}), TIME_DECIMALS["timings"]),
    }
