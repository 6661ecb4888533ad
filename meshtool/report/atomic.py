"""Atomic writes of the report's files, through :mod:`meshtool.io.atomic` (temp file, fsync,
``os.replace``)."""

from __future__ import annotations

import json
from pathlib import Path

from ..io.atomic import atomic_write_bytes

__all__ = ["write_bytes_atomic", "write_text_atomic", "write_json_atomic"]


def write_bytes_atomic(path, data: bytes) -> Path:
    """Write ``data`` to ``path``: readers see the old file or the whole new one."""
    atomic_write_bytes(path, data)
    return Path(path)


def write_text_atomic(path, text: str) -> Path:
    """:func:`write_bytes_atomic` for UTF-8 text."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path, obj) -> Path:
    """Write ``obj`` as JSON (strict: NaN and infinity are refused, never written)."""
    return write_text_atomic(path, json.dumps(obj, indent=1, allow_nan=False) + "\n")
