"""The report's plots (matplotlib, Agg), drawn only from the report document (``report.json``).

Each function takes the document (and a mesh entry of it) and returns PNG bytes
(:func:`meshtool.report.pictures.png_bytes`: a compact palette PNG).
"""

from __future__ import annotations

import numpy as np

from .data import histogram_edges
from .pictures import png_bytes

__all__ = ["shading_error_time_figure", "pareto", "library_skip_figure", "library_false_skip_figure", "library_conservative_figure",
           "mesh_skip_figure", "mesh_distribution_figure"]

CRITERION_LABEL = {"eta": "eta (eq. 1)", "eta-quadratic": "eta, quadratic form",
                   "eta-linear": "eta, linear form", "bound": "bound (exact)"}
DPI = 100


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"font.size": 8, "axes.titlesize": 9, "axes.labelsize": 8,
                         "legend.fontsize": 7, "axes.grid": True, "grid.alpha": 0.3})
    return plt


def _tkey(t) -> str:
    return repr(float(t))


def _rate(level, criterion, threshold):
    for r in level["rates"]:
        if r["criterion"] == criterion and r["threshold"] == threshold:
            return r
    raise KeyError((criterion, threshold))


def _grid(plt, n, *, width=9.0, height_per_row=2.8):
    cols = 2 if n > 1 else 1
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(width, height_per_row * rows + 0.4), dpi=DPI,
                             squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return fig, axes.ravel()[:n]


def _legend(ax, **kw):
    """A legend only when something is labelled (no warning on an empty library)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kw)


def _ratio_xlim(ax, edges, counts):
    """Zoom a bound / eta histogram on its non-empty bins (with a margin)."""
    c = np.flatnonzero(np.asarray(counts) > 0)
    if c.size:
        e = np.asarray(edges)
        ax.set_xlim(max(e[c[0]] - 0.05, 0.0), e[c[-1] + 1] + 0.05)


def library_skip_figure(doc: dict, *, key: str = "skip_rate") -> bytes:
    """Skip rate (% of faces) against face count (log x), per criterion at the reference
    threshold: one thin line per mesh (its levels) and the pooled library aggregate."""
    plt = _plt()
    p = doc["parameters"]
    t = p["reference_threshold"]
    crits = p["criteria"]
    fig, axes = _grid(plt, len(crits))
    meshes = doc["meshes"]
    agg = doc["library"]["aggregate"]
    for ax, c in zip(axes, crits):
        for m in meshes:
            x = [lv["faces"] for lv in m["levels"]]
            y = [100 * (_rate(lv, c, t)[key] or 0.0) for lv in m["levels"]]
            ax.plot(x, y, marker=".", lw=0.8, alpha=0.7,
                    label=m["name"] if len(meshes) <= 8 else None)
        if agg:
            ax.plot([b["faces_geomean"] for b in agg],
                    [100 * (b["rates"][c][_tkey(t)][key] or 0.0) for b in agg],
                    color="black", lw=2.2, marker="o", ms=4, label="library (pooled)")
        ax.set_xscale("log")
        ax.set_ylim(-3, 103)
        ax.set_xlabel("faces per level (count, log scale)")
        ylab = {"skip_rate": "skip rate (% of faces)",
                "false_skip_rate": "false skips (% of faces)"}[key]
        ax.set_ylabel(ylab)
        ax.set_title(f"{CRITERION_LABEL.get(c, c)} <= {t:g}")
    _legend(axes[0], loc="best")
    return png_bytes(fig, tight=True)


def library_false_skip_figure(doc: dict) -> bytes:
    """False-skip rate (faces a criterion lets skip whose bound is above the threshold, % of
    faces) against face count for the approximations, at the reference threshold."""
    plt = _plt()
    p = doc["parameters"]
    t = p["reference_threshold"]
    crits = [c for c in p["criteria"] if c != "bound"]
    if not crits:
        crits = list(p["criteria"])
    fig, axes = _grid(plt, len(crits), height_per_row=2.6)
    agg = doc["library"]["aggregate"]
    for ax, c in zip(axes, crits):
        for m in doc["meshes"]:
            ax.plot([lv["faces"] for lv in m["levels"]],
                    [100 * _rate(lv, c, t)["false_skip_rate"] for lv in m["levels"]],
                    marker=".", lw=0.8, alpha=0.7,
                    label=m["name"] if len(doc["meshes"]) <= 8 else None)
        if agg:
            ax.plot([b["faces_geomean"] for b in agg],
                    [100 * b["rates"][c][_tkey(t)]["false_skip_rate"] for b in agg],
                    color="black", lw=2.2, marker="o", ms=4, label="library (pooled)")
        ax.set_xscale("log")
        ax.set_ylim(-3, 103)
        ax.set_xlabel("faces per level (count, log scale)")
        ax.set_ylabel("false skips (% of faces)")
        ax.set_title(f"{CRITERION_LABEL.get(c, c)} <= {t:g}, bound > {t:g}")
    _legend(axes[0], loc="best")
    return png_bytes(fig, tight=True)


def library_conservative_figure(doc: dict) -> bytes:
    """How conservative eta is: median (and 5-95 % band) of bound / eta per level against face
    count, and the pooled histogram of bound / eta over every level of the library."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.0), dpi=DPI)
    edges = None
    pooled = None
    for m in doc["meshes"]:
        x, med, lo, hi = [], [], [], []
        for lv in m["levels"]:
            d = lv["distributions"]["bound_over_eta"]
            if d["n"]:
                x.append(lv["faces"])
                med.append(d["quantiles"]["p50"])
                lo.append(d["quantiles"]["p5"])
                hi.append(d["quantiles"]["p95"])
            cnt = np.asarray(d["counts"], dtype=np.float64)
            edges = np.asarray(histogram_edges(doc, d, "bound_over_eta"))
            pooled = cnt if pooled is None else pooled + cnt
        if x:
            line, = a1.plot(x, med, marker=".", lw=0.8,
                            label=m["name"] if len(doc["meshes"]) <= 8 else None)
            a1.fill_between(x, lo, hi, color=line.get_color(), alpha=0.12, lw=0)
    a1.set_xscale("log")
    a1.set_xlabel("faces per level (count, log scale)")
    a1.set_ylabel("bound / eta (ratio, median; band 5-95 %)")
    a1.set_title("exact worst error over eq. (1), per face")
    _legend(a1, loc="best")
    if pooled is not None and pooled.sum() > 0:
        a2.stairs(100 * pooled / pooled.sum(), edges, fill=True, alpha=0.6)
        _ratio_xlim(a2, edges, pooled)
    a2.set_xlabel("bound / eta (ratio)")
    a2.set_ylabel("faces (% of all levels)")
    a2.set_title("all levels of the library")
    return png_bytes(fig, tight=True)


def mesh_skip_figure(doc: dict, mesh: dict) -> bytes:
    """Skip rate (% of faces) against face count for one mesh: a panel per criterion, a line
    per threshold."""
    plt = _plt()
    p = doc["parameters"]
    fig, axes = _grid(plt, len(p["criteria"]), height_per_row=2.5)
    x = [lv["faces"] for lv in mesh["levels"]]
    cmap = plt.get_cmap("viridis")
    ts = p["thresholds"]
    for ax, c in zip(axes, p["criteria"]):
        for i, t in enumerate(ts):
            ax.plot(x, [100 * _rate(lv, c, t)["skip_rate"] for lv in mesh["levels"]],
                    marker=".", color=cmap(i / max(len(ts) - 1, 1)), label=f"<= {t:g}")
        ax.set_xscale("log")
        ax.set_ylim(-3, 103)
        ax.set_xlabel("faces per level (count, log scale)")
        ax.set_ylabel("skip rate (% of faces)")
        ax.set_title(CRITERION_LABEL.get(c, c))
    _legend(axes[0], loc="best", title="threshold")
    return png_bytes(fig, tight=True)


def mesh_distribution_figure(doc: dict, mesh: dict) -> bytes:
    """Histograms per level of eta, bound (log x, relative diffuse error) and bound / eta."""
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(10, 2.9), dpi=DPI)
    cmap = plt.get_cmap("plasma")
    n = len(mesh["levels"])
    t = doc["parameters"]["reference_threshold"]
    ratio_counts = 0
    for i, lv in enumerate(mesh["levels"]):
        col = cmap(0.9 * i / max(n - 1, 1))
        ratio_counts = ratio_counts + np.asarray(lv["distributions"]["bound_over_eta"]["counts"])
        for ax, key in zip(axes, ("eta", "bound", "bound_over_eta")):
            d = lv["distributions"][key]
            cnt = np.asarray(d["counts"], dtype=np.float64)
            if cnt.sum() > 0:
                ax.stairs(100 * cnt / max(d["n"], 1), histogram_edges(doc, d, key), color=col,
                          label=f"{lv['name']} ({lv['faces']:,})")
    for ax, key in zip(axes[:2], ("eta", "bound")):
        ax.set_xscale("log")
        ax.axvline(t, color="black", ls="--", lw=0.8)
        ax.set_xlabel(f"{key} (relative diffuse error, log scale)")
        ax.set_ylabel("faces (% of level)")
        ax.set_title(f"{key} per level (dashed: threshold {t:g})")
    if mesh["levels"]:
        first = mesh["levels"][0]["distributions"]["bound_over_eta"]
        _ratio_xlim(axes[2], histogram_edges(doc, first, "bound_over_eta"), ratio_counts)
    axes[2].set_xlabel("bound / eta (ratio)")
    axes[2].set_ylabel("faces (% of level)")
    axes[2].set_title("how conservative eta is")
    _legend(axes[0], loc="upper left", fontsize=6, title="level (faces)")
    return png_bytes(fig, tight=True)


def bench_shading_figure(result: dict) -> bytes:
    """The shading benchmark's error against time (:func:`shading_error_time_figure`)."""
    _plt()
    return png_bytes(shading_error_time_figure(result, figsize=(11.5, 4.2)), tight=True)


def pareto(points):
    """Indices of the non-dominated (time, error) points, by increasing time."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front = []
    best = np.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def shading_error_time_figure(result, set_name: str | None = None, floor: float = 1e-9, figsize=(18, 5.5)):
    """Error against time (log axes): diffuse max, diffuse mean, specular n = 32 max; Pareto fronts.

    A matplotlib figure of one set (default ``all``, else the last); errors below ``floor``
    (exact) are drawn at ``floor``; ``figsize`` in inches.
    """
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    sets = result["sets"]
    s = next((x for x in sets if x["name"] == (set_name or "all")), sets[-1])
    fig, axes = plt.subplots(1, 3, figsize=figsize)
    panels = [("diffuse", None, "max"), ("diffuse", None, "mean"), ("specular, n = 32", "32", "max")]
    for ax, (title, key, stat) in zip(axes, panels):
        pts, labels = [], []
        for label, e in s["methods"].items():
            err = e["diffuse"][stat] if key is None else e["specular"][key][stat]
            pts.append((e["ns_per_fragment_best"], max(err, floor)))
            labels.append(label)
        for (x, y), label in zip(pts, labels):
            adaptive = label.startswith("adaptive")
            tiered = label.startswith("tiered")
            e = s["methods"][label]
            ax.plot([x], [y], "^" if tiered else ("s" if adaptive else "o"),
                    color="tab:green" if tiered else ("tab:orange" if adaptive else "tab:blue"))
            tag = label
            if tiered:
                tag = f"{label} ({100 * e['skip_rate_fragments']:.0f} % none)"
            elif adaptive:
                tag = f"{label} ({100 * e['skip_rate_fragments']:.0f} % skip)"
            ax.annotate(tag, (x, y), textcoords="offset points", xytext=(5, 4), fontsize=8)
        front = pareto(pts)
        ax.plot([pts[i][0] for i in front], [pts[i][1] for i in front], "--", color="gray",
                lw=1, label="Pareto front")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("ns per fragment (best of the rounds per chunk, 1 thread)")
        ax.set_ylabel(f"{stat} relative error ({floor:g} = exact)")
        ax.set_title(f"{title}: {s['name']}, {s['n_fragments']} fragments")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="center right", fontsize=8)
    fig.tight_layout()
    return fig

