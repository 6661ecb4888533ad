"""Atomic writes of the report's files, through :mod:`meshtool.io.atomic` (temp file, fsync,
``os.replace``)."""

from __future__ import annotations

import json
from pathlib import Path

from ..io.atomic import atomic_write_bytes

__all__ = ["write_bytes_atomic", "write_text_atomic", "write_json_atomic", "json_lines"]


def write_bytes_atomic(path, data: bytes) -> Path:
    """Write ``data`` to ``path``: readers see the old file or the whole new one."""
    atomic_write_bytes(path, data)
    return Path(path)


def write_text_atomic(path, text: str) -> Path:
    """:func:`write_bytes_atomic` for UTF-8 text."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path, obj, *, compact: bool = False) -> Path:
    """Write ``obj`` as JSON (strict: NaN and infinity are refused, never written).

    ``compact``: no spaces, one line per top-level key and per item of a top-level list (a
    report's meshes: a line each, greppable and diffable), instead of an indented tree; the
    same JSON value, about 40 % fewer bytes.
    """
    if not compact:
        return write_text_atomic(path, json.dumps(obj, indent=1, allow_nan=False) + "\n")
    return write_text_atomic(path, json_lines(obj))


def json_lines(obj) -> str:
    """The compact layout of :func:`write_json_atomic` (any JSON value; a dict is laid out by
    its keys, a list in a dict value by its items)."""
    def dumps(x):
        return json.dumps(x, separators=(",", ":"), allow_nan=False)

    if not isinstance(obj, dict):
        return dumps(obj) + "\n"
    lines = []
    for k, v in obj.items():
        if isinstance(v, list) and v:
            v_text = "[\n" + ",\n".join(dumps(x) for x in v) + "\n]"
        else:
            v_text = dumps(v)
        lines.append(f"{dumps(str(k))}:{v_text}")
    return "{\n" + ",\n".join(lines) + "\n}\n"
