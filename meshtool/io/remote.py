"""Inputs and outputs at fsspec URLs (``s3://``, ``gs://``, ``abfs://``, ``file://``, ...).

A batch whose inputs or output folder are URLs reads and writes through fsspec, so every
worker of a cluster reaches them without a shared file system. Each file is staged: the
worker copies the input (for ``.gltf``, with the buffers and images it references) into a
local temporary folder, bakes it with the same code as a local file, and uploads the
outputs, the main file last. An upload is atomic where the store is: an object store's PUT
makes the object appear complete or not at all; on a file-like store (``file://``, sftp)
meshtool uploads to a hidden temporary name and renames it.

Plain paths never come here: a shared file system mounted on every worker is the other way.
fsspec, and the package of each protocol (s3fs, gcsfs, adlfs), are imported only for URLs.
"""

from __future__ import annotations

import json
import os
import re
import uuid
from pathlib import Path, PurePosixPath
from urllib.parse import unquote

from ..errors import BadParameterError

__all__ = ["is_url", "filesystem", "list_meshes", "join", "stage_in", "upload", "exists_set",
           "write_bytes", "input_stamp"]

_URL = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*://")


def is_url(path) -> bool:
    """Whether ``path`` is a URL (``PROTOCOL://...``) rather than a local path."""
    return isinstance(path, str) and bool(_URL.match(path))


def filesystem(url: str):
    """``(fs, path)`` of ``url`` (fsspec); a clear error when fsspec or the protocol is missing."""
    try:
        import fsspec
    except ImportError:
        raise BadParameterError("URLs need fsspec (pip install fsspec, and s3fs / gcsfs / adlfs "
                                "for their protocols)", url) from None
    try:
        return fsspec.core.url_to_fs(url)
    except (ImportError, ValueError) as exc:
        raise BadParameterError(f"cannot open this URL: {' '.join(str(exc).split())}",
                                url) from None


def _url(fs, path: str) -> str:
    return fs.unstrip_protocol(path)


def list_meshes(url: str, extensions) -> list[tuple[str, PurePosixPath]]:
    """``(file URL, path relative to url)`` of the mesh files at ``url`` (a file or a folder,
    searched recursively), sorted.

    Raises
    ------
    BadParameterError
        Nothing exists at ``url``.
    """
    fs, path = filesystem(url)
    try:
        if fs.isdir(path):
            base = path.rstrip("/")
            found = sorted(p for p in fs.find(base)
                           if os.path.splitext(p)[1].lower() in extensions
                           and not os.path.basename(p).startswith("."))
            return [(_url(fs, p), PurePosixPath(p[len(base):].lstrip("/"))) for p in found]
        if fs.exists(path):
            return [(url, PurePosixPath(PurePosixPath(path).name))]
    except OSError as exc:
        raise BadParameterError(f"cannot list: {exc}", url) from None
    raise BadParameterError("no such file or folder", url)


def join(base: str, rel) -> str:
    """``base`` URL joined with a relative POSIX path."""
    return base.rstrip("/") + "/" + PurePosixPath(rel).as_posix()


def exists_set(url: str) -> set:
    """URLs of every file under ``url`` (one listing, for many existence checks)."""
    fs, path = filesystem(url)
    try:
        return {_url(fs, p) for p in fs.find(path.rstrip("/"))} if fs.isdir(path) else set()
    except OSError:
        return set()


def input_stamp(url: str) -> dict | None:
    """``{"size", "mtime_ns"}`` of a URL's object as the store reports it (None if unknown)."""
    fs, path = filesystem(url)
    try:
        info = fs.info(path)
    except OSError:
        return None
    mtime = info.get("mtime", info.get("LastModified", info.get("updated", info.get("created"))))
    if hasattr(mtime, "timestamp"):
        mtime = mtime.timestamp()
    try:
        mtime_ns = int(round(float(mtime) * 1e9))
    except (TypeError, ValueError):
        mtime_ns = 0
    return {"size": int(info.get("size") or 0), "mtime_ns": mtime_ns}


def stage_in(url: str, folder: Path) -> Path:
    """Copy ``url`` into ``folder`` (a ``.gltf`` with the relative files it references);
    returns the local path of the main file, named as in the URL.

    Raises
    ------
    OSError
        The store could not be read (``FileNotFoundError`` when the object is missing).
    """
    fs, path = filesystem(url)
    local = folder / PurePosixPath(path).name
    fs.get_file(path, str(local))
    if local.suffix.lower() == ".gltf":
        try:
            doc = json.loads(local.read_bytes())
        except ValueError:
            return local                      # the reader reports the bad file
        parent = PurePosixPath(path).parent
        for item in list(doc.get("buffers") or []) + list(doc.get("images") or []):
            uri = item.get("uri") if isinstance(item, dict) else None
            if not isinstance(uri, str) or uri.startswith("data:") or is_url(uri):
                continue
            rel = PurePosixPath(unquote(uri))
            if rel.is_absolute() or ".." in rel.parts:
                continue                      # never outside the staging folder
            target = folder / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            try:
                fs.get_file(str(parent / rel), str(target))
            except FileNotFoundError:
                pass                          # the reader reports the missing file
    return local


def upload(local_main: Path, url: str) -> None:
    """Upload ``local_main`` and the files beside it (a ``.gltf``'s ``.bin`` and images) to
    ``url`` and beside it: the others first, the main file last, each atomically where the
    store allows (see the module doc)."""
    fs, path = filesystem(url)
    parent = PurePosixPath(path).parent
    fs.makedirs(str(parent), exist_ok=True)
    others = [p for p in sorted(local_main.parent.rglob("*")) if p.is_file() and p != local_main]
    for p in others + [local_main]:
        rel = p.relative_to(local_main.parent).as_posix()
        target = str(parent / rel) if p != local_main else path
        _put(fs, p, target)


def _object_store(fs) -> bool:
    protocols = fs.protocol if isinstance(fs.protocol, (tuple, list)) else (fs.protocol,)
    return bool({"s3", "s3a", "gs", "gcs", "az", "abfs", "abfss", "adl", "memory", "http",
                 "https", "oss"} & set(protocols))


def _put(fs, local: Path, target: str) -> None:
    if _object_store(fs):
        fs.put_file(str(local), target)       # a PUT: the object appears complete or not
        return
    tmp = str(PurePosixPath(target).parent / f".{PurePosixPath(target).name}."
              f"{uuid.uuid4().hex[:8]}.meshtool-tmp")
    fs.put_file(str(local), tmp)
    try:
        fs.mv(tmp, target)
    except BaseException:
        try:
            fs.rm(tmp)
        except OSError:
            pass
        raise


def write_bytes(url: str, data: bytes) -> None:
    """Write ``data`` to ``url`` (atomically where the store allows)."""
    import tempfile
    with tempfile.TemporaryDirectory(prefix="meshtool-") as d:
        p = Path(d) / PurePosixPath(filesystem(url)[1]).name
        p.write_bytes(data)
        upload(p, url)
