"""Resume that checks outputs: when a file's outputs may be kept, and why not.

A file cannot hold its own size or checksum, so the record of what was written lives next to
the outputs, in the output folder's manifest (:data:`MANIFEST_NAME`, JSON lines, one line per
baked file, appended by the batch process as each file completes; the last line for an output
wins). An output is up to date only if all of these hold (:func:`check_up_to_date`):

1. it is a meshtool output (its record: PLY header, glTF ``asset.extras``) of the same schema,
   parameters and layout, recording the input's current size and modification time;
2. the manifest has its entry, for the same input, parameters and layout;
3. the main file and every companion file (glTF buffers, images) exist with the sizes
   recorded when they were written;
4. the checksums match: the per-face flags of a PLY output (read back, :func:`flags_digest`),
   the bytes of every other file (sha256).

Anything else is rebaked, and the result's ``reason`` says which check failed.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from ._bake import (SCHEMA_VERSION, flags_digest, input_stamp, json_safe, read_output_record,
                    read_ply_flags, sha256_file)

__all__ = ["MANIFEST_NAME", "read_manifest", "append_manifest", "manifest_entry",
           "check_up_to_date", "NotMeshtoolOutput"]

#: The manifest of an output folder: what each bake wrote (names, sizes, checksums).
MANIFEST_NAME = ".meshtool-manifest.jsonl"


class NotMeshtoolOutput(Exception):
    """An existing output file that meshtool did not write (it is never replaced silently)."""


def read_manifest(outdir) -> dict:
    """``{output name: entry}`` of an output folder's manifest ({} when there is none).

    Lines that do not parse (a run killed while appending) are ignored.
    """
    path = Path(outdir) / MANIFEST_NAME
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return {}
    out = {}
    for line in text.splitlines():
        try:
            e = json.loads(line)
        except ValueError:
            continue
        if isinstance(e, dict) and isinstance(e.get("output"), str):
            out[e["output"]] = e
    return out


def append_manifest(outdir, entries) -> None:
    """Append entries to the manifest (one ``write`` per line on an ``O_APPEND`` file, so
    that two batches into one folder interleave whole lines)."""
    lines = [json.dumps(json_safe(e), sort_keys=True, separators=(",", ":")) + "\n"
             for e in entries]
    if not lines:
        return
    fd = os.open(Path(outdir) / MANIFEST_NAME, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    try:
        for line in lines:
            os.write(fd, line.encode("utf-8"))
    finally:
        os.close(fd)


def manifest_entry(name: str, src, params_json: dict, layout: str, files, flags_sha256,
                   stats: dict | None) -> dict:
    """The manifest line of an output ``name`` (relative to the output folder)."""
    return {"output": name, "schema": SCHEMA_VERSION,
            "input": {"path": str(src), **(input_stamp(src) or {})},
            "parameters": params_json, "layout": layout, "files": list(files),
            "flags_sha256": flags_sha256, "stats": stats}


def _params_diff(have: dict | None, want: dict) -> str:
    have = have if isinstance(have, dict) else {}
    changed = [f"{k} {have.get(k)!r} -> {want.get(k)!r}" for k in sorted(set(have) | set(want))
               if have.get(k) != want.get(k)]
    return "parameters changed (" + ", ".join(changed) + ")" if changed else "parameters changed"


def check_up_to_date(src, dst, params_json: dict, layout: str, entry: dict | None,
                     outdir) -> tuple[dict | None, str]:
    """Whether ``dst`` (and its companions) may be kept for ``src`` with ``params_json``.

    Returns
    -------
    (record or None, reason)
        The output's record when up to date (``reason`` then says so), else None and the
        reason it must be rebaked.

    Raises
    ------
    NotMeshtoolOutput
        ``dst`` exists but is not a meshtool output.
    """
    src, dst = Path(src), Path(dst)
    if not dst.exists():
        return None, "no output yet"
    try:
        rec = read_output_record(dst)
    except Exception:  # noqa: BLE001 - an unreadable record: rebake (it was ours or not)
        rec = None
    if rec is None:
        if entry is None:
            raise NotMeshtoolOutput(str(dst))
        return None, f"output {dst.name} has no readable meshtool record (damaged)"
    if rec.get("schema") != SCHEMA_VERSION:
        return None, f"output written by another schema ({rec.get('schema')})"
    want = json_safe(params_json)
    if rec.get("parameters") != want:
        return None, _params_diff(rec.get("parameters"), want)
    if rec.get("layout", layout) != layout:
        return None, f"glTF layout changed ({rec.get('layout')} -> {layout})"
    stamp = input_stamp(src)
    inp = rec.get("input") or {}
    if stamp is None or inp.get("size") != stamp["size"] or inp.get("mtime_ns") != stamp["mtime_ns"]:
        return None, "input changed (its size or modification time is not the recorded one)"
    if entry is None:
        return None, "no record of the written files in the manifest"
    if (entry.get("parameters") != want or entry.get("layout") != layout
            or (entry.get("input") or {}).get("size") != stamp["size"]
            or (entry.get("input") or {}).get("mtime_ns") != stamp["mtime_ns"]):
        return None, "the manifest records another bake of this output"
    files = entry.get("files") or []
    if not files:
        return None, "the manifest lists no files for this output"
    for k, f in enumerate(files):
        p = Path(outdir) / f["name"]
        try:
            size = p.stat().st_size
        except OSError:
            return None, f"{'output' if k == 0 else 'companion file'} {f['name']} is missing"
        if size != f.get("size"):
            return None, (f"{f['name']} is {size:,} bytes, {f.get('size'):,} when written "
                          "(truncated or replaced)")
        if "sha256" in f and sha256_file(p) != f["sha256"]:
            return None, f"{f['name']}: checksum differs from the one recorded when written"
    if dst.suffix.lower() == ".ply":
        try:
            flags = read_ply_flags(dst)
        except Exception:  # noqa: BLE001 - unparsable: rebake
            flags = None
        if flags is None or flags_digest(flags) != entry.get("flags_sha256"):
            return None, f"{dst.name}: its flags differ from the ones written (checksum)"
    return rec, "outputs verified (sizes, checksums)"
