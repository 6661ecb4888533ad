"""The survival matrix: each input baked in every encoding (rows), passed through every
downstream step (columns); a cell says how many flags survived and how many of those
``meshtool verify`` finds unsafe (docs/integration.md).

    m = run_matrix(["data/default.ply"], "work/", rows=("split", "features"),
                   steps=("gltfpack", "gltfpack -ke"), jobs=2)
    print(table(m))                 # markdown: "survived % / unsafe" per row and step
    summary(m)                      # {row: {step: {"text", "faces", "survived", ...}}}

One task per input on the batch engine (:func:`meshtool.batch.run_files`); each bakes its
rows and runs its steps in turn (a tool's output is the next cell's input nowhere: every
step starts from the bake).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import BadParameterError
from ..loading import load
from ..pipeline import bake, save
from .faces import face_flags, survival
from .steps import ROWS, STEPS, missing_tool

__all__ = ["InputCells", "bake_row", "input_cells", "run_matrix", "table", "summary",
           "check_steps", "check_rows", "cell_text"]

#: Statuses of a cell: the step ran; it does not read the row's format; its tool (or
#: usd-core for the usd row) is not installed here; the bake or the step failed.
OK, NOT_APPLICABLE, TOOL_MISSING, ERROR = "ok", "n/a", "tool missing", "err"


@dataclass(frozen=True)
class InputCells:
    """The cells of one input (every row x step), as one task of the batch engine returns them.

    Attributes
    ----------
    path : str
    cells : tuple of dict
        ``{"input", "row", "step", "status", ...}``; an ``ok`` cell adds ``faces``,
        ``faces_reference``, ``matched``, ``survived``, ``fraction``, ``unsafe``,
        ``output`` and ``seconds``; an ``err`` cell ``error``, a ``tool missing`` one ``reason``.
    seconds : float
        Wall time of the input (bakes, tools, matching, verify).
    warnings : tuple of str
    """

    path: str
    cells: tuple = ()
    seconds: float = 0.0
    warnings: tuple = field(default=())


def _names(values, known, what: str) -> list:
    """``values`` (a comma-separated string or names) as a list of names in ``known``."""
    if isinstance(values, str):
        values = [v.strip() for v in values.split(",") if v.strip()]
    values = list(values)
    unknown = [v for v in values if v not in known]
    if unknown:
        raise BadParameterError(f"unknown {what}s {unknown}; choose from {list(known)}")
    if not values:
        raise BadParameterError(f"at least one downstream {what} is needed")
    return values


def check_steps(steps) -> list:
    """``steps`` as a list of known column names (a comma-separated string or names)."""
    return _names(steps, STEPS, "step")


def check_rows(rows) -> list:
    """``rows`` as a list of known encodings (a comma-separated string or names)."""
    return _names(rows, ROWS, "row")


def bake_row(src, row: str, out) -> Path:
    """``src`` baked (the defaults of ``meshtool bake``) in one row's encoding into ``out``;
    the output path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    src = Path(src)
    mesh = load(src)
    result = bake(mesh)
    if row == "usd":
        from ..io.usd_write import write_usd
        from ..usd_export import stage_input_from_bake
        return Path(write_usd(out / (src.stem + ".usd"),
                              stage_input_from_bake(mesh, result)).path)
    dst = out / (src.stem + (".ply" if row == "ply" else ".glb"))
    kw = {} if row == "ply" else {"gltf_layout": row}
    return Path(save(result, dst, **kw).path)


def _usd_missing() -> str | None:
    import importlib.util
    return None if importlib.util.find_spec("pxr") else "usd-core (pxr) is not installed"


def _unsafe(path):
    from ..verify import verify
    try:
        return verify(path).unsafe
    except Exception as exc:  # noqa: BLE001 - an output verify cannot read is a cell
        return f"err: {str(exc).split(': ', 1)[-1][:80]}"


def input_cells(src, outdir, rows=ROWS, steps=tuple(STEPS), log=None) -> InputCells:
    """The cells of one input: baked in each row's encoding under ``outdir/ROW/baked``, each
    step's output under ``outdir/ROW/STEP``."""
    t_in = time.perf_counter()
    src = Path(src)
    cells = []
    for row in rows:
        base = Path(outdir) / row
        head = [{"input": src.name, "row": row, "step": name} for name in steps]
        no_usd = _usd_missing() if row == "usd" else None
        if no_usd:
            cells += [{**c, "status": TOOL_MISSING, "reason": no_usd} for c in head]
            continue
        try:
            baked = bake_row(src, row, base / "baked")
            ref = face_flags(baked)
        except Exception as exc:  # noqa: BLE001 - a row that cannot bake is its cells
            msg = f"bake failed: {' '.join(str(exc).split())[:300]}"
            cells += [{**c, "status": ERROR, "error": msg} for c in head]
            continue
        for cell in head:
            step = STEPS[cell["step"]]
            if row not in step.rows:
                cells.append({**cell, "status": NOT_APPLICABLE})
                continue
            why = missing_tool(step.tool)
            if why:
                cells.append({**cell, "status": TOOL_MISSING, "reason": why})
                continue
            folder = base / step.name.replace(" ", "_").replace(".", "")
            folder.mkdir(parents=True, exist_ok=True)
            t0 = time.perf_counter()
            try:
                dst = step.run(baked, folder)
                cell.update(status=OK, output=str(dst), **survival(ref, face_flags(dst)))
                cell["unsafe"] = _unsafe(dst)
            except Exception as exc:  # noqa: BLE001 - a failing tool is a cell
                cell.update(status=ERROR, error=" ".join(str(exc).split())[:300])
            cell["seconds"] = round(time.perf_counter() - t0, 3)
            if log:
                log(f"{src.name} {row} {step.name}: {cell.get('fraction', cell['status'])}")
            cells.append(cell)
    return InputCells(path=str(src), cells=tuple(cells), seconds=time.perf_counter() - t_in)


def _input_task(args) -> InputCells:
    """One input on the batch engine: ``(path, outdir, rows, steps)``."""
    path, outdir, rows, steps = args
    return input_cells(path, outdir, rows, steps)


def _size(args):
    from ..batch import input_bytes
    return input_bytes(args[0])


def run_matrix(inputs, outdir, *, rows=ROWS, steps=tuple(STEPS), jobs: int | None = 1,
               executor=None, log=print, json_path=None) -> dict:
    """Every input in every row through every step.

    Parameters
    ----------
    inputs : sequence of path
        Mesh files (any format ``meshtool bake`` reads).
    outdir : path
        Working folder: ``outdir/N-STEM/ROW/...`` per input (N its position).
    rows, steps : sequence of str or comma-separated str
        Encodings (:data:`ROWS`) and columns (:data:`STEPS`).
    jobs, executor
        The batch engine's (:func:`meshtool.batch.run_files`): one task per input.
    log : callable, optional
        ``log(line)`` after each input (and each cell when ``jobs=1``).
    json_path : path, optional
        The matrix is written there after each input as well.

    Returns
    -------
    dict
        ``{"rows", "steps", "inputs", "cells", "verify": True, "seconds", "table"}``, cells
        in input order (then row, step), ``table`` the cells summed over the inputs
        (:func:`summary`: what the table and ``meshtool report --downstream`` show).
    """
    from ..batch import run_files
    rows, steps = check_rows(rows), check_steps(steps)
    inputs = [Path(p) for p in inputs]
    items = [(str(p), str(Path(outdir) / f"{i}-{p.stem}"), tuple(rows), tuple(steps))
             for i, p in enumerate(inputs)]
    t0 = time.perf_counter()
    done: dict = {}

    def matrix_of(records):
        m = {"rows": rows, "steps": steps, "inputs": [str(p) for p in inputs],
             "cells": [c for r in records for c in r.cells], "verify": True,
             "seconds": {"total": round(time.perf_counter() - t0, 3),
                         "inputs": {r.path: round(r.seconds, 3) for r in records}}}
        m["table"] = summary(m)
        return m

    def progress(rec):
        done[rec.path] = rec
        if log:
            log(f"{Path(rec.path).name}: {len(rec.cells)} cells, {rec.seconds:.1f} s")
        if json_path:
            Path(json_path).write_text(json.dumps(matrix_of(list(done.values())), indent=1))

    def failed(item, reason):
        return InputCells(path=item[0], cells=tuple(
            {"input": Path(item[0]).name, "row": r, "step": s, "status": ERROR,
             "error": f"task failed on every try: {reason}"} for r in rows for s in steps))

    if jobs == 1 and executor is None and log:    # cell by cell, in this process
        records = []
        for it in items:
            records.append(input_cells(*it, log=log))
            progress(records[-1])
    else:
        records = run_files(_input_task, items, jobs=jobs, executor=executor,
                            progress=progress, failed=failed, size_of=_size,
                            attach=lambda rec, lines: rec, key_prefix="meshtool-downstream",
                            preload=["meshtool.downstream.matrix", "meshtool.verify"])
    m = matrix_of(records)
    if json_path:
        Path(json_path).write_text(json.dumps(m, indent=1))
    return m


def _pct(frac: float) -> str:
    return f"{100 * frac:.1f}%" if frac not in (0.0, 1.0) else f"{int(100 * frac)}%"


def summary(matrix: dict) -> dict:
    """Per row and step, the cells summed over the inputs: ``{row: {step: {"status", "text",
    "inputs", "faces", "survived", "fraction", "unsafe", "errors", "reason"}}}``; ``text``
    is the table's cell ("97.3% / 12": survived faces / the output faces, verify's unsafe
    skip faces; "n/a", "n/a (tool missing)", "err")."""
    out: dict = {}
    for row in matrix["rows"]:
        out[row] = {}
        for step in matrix["steps"]:
            cs = [c for c in matrix["cells"] if c["row"] == row and c["step"] == step]
            ok = [c for c in cs if c["status"] == OK]
            errs = [c for c in cs if c["status"] == ERROR]
            missing = [c for c in cs if c["status"] == TOOL_MISSING]
            s = {"inputs": len(cs), "errors": len(errs), "faces": None, "survived": None,
                 "fraction": None, "unsafe": None, "reason": None,
                 "seconds": round(sum(c.get("seconds", 0.0) for c in cs), 3)}
            if ok:
                faces = sum(c["faces"] for c in ok)
                surv = sum(c["survived"] for c in ok)
                uns = [c.get("unsafe") for c in ok if isinstance(c.get("unsafe"), int)]
                s.update(status=OK, faces=faces, survived=surv,
                         fraction=surv / faces if faces else 0.0,
                         unsafe=sum(uns) if uns else None)
            elif missing:
                s.update(status=TOOL_MISSING, reason=missing[0]["reason"])
            elif errs:
                s.update(status=ERROR, reason=errs[0]["error"])
            else:
                s.update(status=NOT_APPLICABLE)
            s["text"] = cell_text(s)
            out[row][step] = s
    return out


def cell_text(s: dict) -> str:
    """A summed cell as the table shows it."""
    if s["status"] == NOT_APPLICABLE:
        return "n/a"
    if s["status"] == TOOL_MISSING:
        return "n/a (tool missing)"
    if s["status"] == ERROR:
        return "err"
    txt = _pct(s["fraction"])
    if s["errors"]:
        txt += f" ({s['errors']} err)"
    return txt + (f" / {s['unsafe']}" if s["unsafe"] is not None else " / -")


def table(matrix: dict, *, by_step: bool = False) -> str:
    """The matrix as a markdown table (the cells of :func:`summary`): a line per encoding, or
    with ``by_step`` a line per step (docs/integration.md's table)."""
    summ = matrix.get("table") or summary(matrix)
    rows, steps = matrix["rows"], matrix["steps"]
    if by_step:
        lines = ["| step | " + " | ".join(rows) + " |", "|---|" + "---|" * len(rows)]
        lines += [f"| {s} | " + " | ".join(summ[r][s]["text"] for r in rows) + " |"
                  for s in steps]
        return "\n".join(lines)
    lines = ["| encoding | " + " | ".join(steps) + " |", "|---|" + "---|" * len(steps)]
    lines += [f"| {r} | " + " | ".join(summ[r][s]["text"] for s in steps) + " |" for r in rows]
    return "\n".join(lines)
