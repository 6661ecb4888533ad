"""Per-file results of a batch, their warnings, and the summary written from them."""

from __future__ import annotations

import json
import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..errors import MeshtoolError
from ..io.remote import is_url
from ._bake import SCHEMA_VERSION, BakeParameters, json_safe

__all__ = ["FileResult", "BAKED", "UP_TO_DATE", "FAILED", "STATUSES", "merge_warnings",
           "file_result", "write_summary", "one_line"]

#: Status of a file that was baked in this run.
BAKED = "baked"
#: Status of a file whose outputs were verified and kept (resume).
UP_TO_DATE = "up to date"
#: Status of a file that could not be done (``error`` says why).
FAILED = "failed"
STATUSES = (BAKED, UP_TO_DATE, FAILED)


@dataclass(frozen=True)
class FileResult:
    """One file of a batch: what summary.json lists (a failed file is data, not a crash).

    Attributes
    ----------
    input, output : str
        Paths (output None when no output path could be made).
    status : str
        ``"baked"``, ``"up to date"`` (outputs verified, kept) or ``"failed"``.
    faces, faces_normalize : int or None
    skip_rate, skip_rate_area : float or None
    faces_highlight : int or None
    seconds : float
        Wall time spent on the file in this run.
    error : str or None
        ``"PATH: reason"`` when the file failed.
    warnings : tuple of str
        Merged: a message repeated (e.g. once per glTF primitive) appears once, with a count.
    effects : dict
        What the guard evaluated (and seconds), when reported.
    reason : str or None
        Why the file was baked (``"no output yet"``, ``"parameters changed"``, ``"output
        a.ply is 120 bytes, 4,096 when written"``, ...) or why it is up to date.
    files : tuple of dict
        Every file written for it: ``{"name", "size"[, "sha256"]}``, names relative to the
        output folder (what resume checks, docs/bake.md).
    dropped : tuple of str
        What the output format could not hold.
    flags_sha256 : str or None
        Digest of the per-face flags of a PLY output (:func:`meshtool.guard.flags_digest`).
    faces_tier : dict or None
        ``{method: faces}`` of a bake with classes (``tiers``), in class order.
    stages : dict
        Per stage of the bake (``read``, ``normals``, ``bake``, ``write``): wall
        ``seconds`` and the process's ``peak_rss_bytes`` at its end (empty when not baked).
    """

    input: str
    output: str | None
    status: str
    faces: int | None = None
    faces_normalize: int | None = None
    skip_rate: float | None = None
    skip_rate_area: float | None = None
    faces_highlight: int | None = None
    seconds: float = 0.0
    error: str | None = None
    warnings: tuple = ()
    effects: dict = field(default_factory=dict)
    reason: str | None = None
    files: tuple = ()
    dropped: tuple = ()
    flags_sha256: str | None = None
    faces_tier: dict | None = None
    stages: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status != FAILED

    def to_json(self) -> dict:
        d = asdict(self)
        d["warnings"] = list(self.warnings)
        d["files"] = [dict(f) for f in self.files]
        d["dropped"] = list(self.dropped)
        if d["faces_tier"] is None:
            del d["faces_tier"]
        return json_safe(d)

    @property
    def tier_shares(self) -> dict | None:
        """``{method: fraction of the faces}`` of a bake with classes, cheapest first (a
        manifest's JSON may hold them in another order), else None."""
        if self.faces_tier is None:
            return None
        from ..kernels.tiers import METHODS
        n = max(self.faces or 0, 1)
        order = sorted(self.faces_tier, key=lambda m: METHODS[m].cost if m in METHODS else 99)
        return {m: self.faces_tier[m] / n for m in order}


def one_line(text) -> str:
    """A message on one line (a bad file is one line on the terminal and in summary.json)."""
    return " ".join(str(text).split())




def merge_warnings(messages) -> tuple:
    """Warnings of one file, each message once: ``"msg"``, or ``"msg (3 times)"`` when the
    same text came several times (once per glTF primitive, say). Tracebacks are kept as
    they are. Order: first occurrence."""
    msgs = [str(m) for m in messages]
    counts = Counter(m for m in msgs if not m.startswith("Traceback"))
    out, seen = [], set()
    for m in msgs:
        if m.startswith("Traceback"):
            out.append(m)
            continue
        if m in seen:
            continue
        seen.add(m)
        out.append(m if counts[m] == 1 else f"{m} ({counts[m]} times)")
    return tuple(out)


def file_result(src, dst, status, t0, stats: dict | None = None, error=None, warnings=(),
                **extra) -> FileResult:
    """A :class:`FileResult` from a bake's statistics (or an error)."""
    stats = stats or {}
    if error is not None:
        error = one_line(error)
    return FileResult(
        input=str(src), output=None if dst is None else str(dst), status=status,
        faces=stats.get("faces"), faces_normalize=stats.get("faces_normalize"),
        skip_rate=stats.get("skip_rate"), skip_rate_area=stats.get("skip_rate_area"),
        faces_highlight=stats.get("faces_highlight"), seconds=time.perf_counter() - t0,
        error=error, warnings=merge_warnings(warnings),
        effects=dict(stats.get("effects") or {}), faces_tier=stats.get("faces_tier"),
        stages=dict(stats.get("stages") or {}), **extra)


def totals(results) -> dict:
    """The totals of a batch: files by status, faces, the pooled skip rate."""
    out = {
        "files": len(results),
        "baked": sum(r.status == BAKED for r in results),
        "up_to_date": sum(r.status == UP_TO_DATE for r in results),
        "failed": sum(r.status == FAILED for r in results),
        "faces": sum(r.faces or 0 for r in results if r.ok),
        "faces_normalize": sum(r.faces_normalize or 0 for r in results if r.ok),
    }
    out["skip_rate"] = (1 - out["faces_normalize"] / out["faces"]) if out["faces"] else 0.0
    return out


def write_summary(results, outdir, params: BakeParameters | None = None, *,
                  layout: str = "split"):
    """Write ``outdir/summary.json`` (atomically) from a batch's FileResults."""
    from .. import __version__
    from ..io.atomic import atomic_write_bytes
    files = [r.to_json() for r in results]
    for f in files:   # tracebacks stay out of the summary
        f["warnings"] = [w for w in f["warnings"] if not w.startswith("Traceback")]
    doc = {"schema": SCHEMA_VERSION, "meshtool": __version__,
           "parameters": None if params is None else params.to_json(), "gltf_layout": layout,
           "totals": totals(results), "files": files}
    data = (json.dumps(json_safe(doc), indent=2, allow_nan=False) + "\n").encode()
    if is_url(outdir):
        from ..io.remote import join, write_bytes
        path = join(str(outdir), "summary.json")
        try:
            write_bytes(path, data)
        except OSError as exc:
            raise MeshtoolError(f"cannot write summary: {exc}", path) from exc
        return path
    path = Path(outdir) / "summary.json"
    try:
        atomic_write_bytes(path, data)
    except OSError as exc:   # e.g. a read-only output folder: a clear error, not a traceback
        raise MeshtoolError(f"cannot write summary: {exc.strerror or exc}", path) from exc
    return path
