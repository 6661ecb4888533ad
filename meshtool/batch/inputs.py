"""The one input expander of every batch command: files and folders -> the files to process.

Local paths are made absolute here, on the client, before anything is submitted: a worker of
a cluster runs in another folder (docs/distributed.md). An input that does not exist is one
failed file, not an aborted batch; an input set that holds no mesh file is an error.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from ..errors import BadFileError
from ..io.remote import is_url

__all__ = ["InputFile", "InputSet", "expand_inputs", "collect_inputs", "NoInputError", "MISSING",
           "input_bytes"]

#: The reason of an input that does not exist.
MISSING = "no such file or folder"


class NoInputError(BadFileError):
    """The inputs hold no mesh file (``"no mesh files found in ..."``)."""


@dataclass(frozen=True)
class InputFile:
    """One file of a batch.

    Attributes
    ----------
    path : str
        Absolute local path, or a URL (``s3://...``) as given.
    rel : str
        Its name under the output folder, before the output extension (posix): the path
        relative to the folder it was found in, or the file name of a file given directly.
    error : str or None
        ``"PATH: reason"`` when it cannot be processed (e.g. it does not exist).
    """

    path: str
    rel: str
    error: str | None = None


@dataclass(frozen=True)
class InputSet:
    """What :func:`expand_inputs` found: files in order, missing inputs among them."""

    files: tuple
    given: tuple

    @property
    def missing(self) -> tuple:
        return tuple(f for f in self.files if f.error is not None)

    def check_not_empty(self) -> None:
        """Raise :class:`NoInputError` when there is nothing at all to process."""
        if not self.files:
            where = ", ".join(self.given) if self.given else "the inputs (none given)"
            raise NoInputError(f"no mesh files found in {where}")


def _absolute(item) -> str:
    return str(item) if is_url(item) else os.path.abspath(os.fspath(item))


def expand_inputs(inputs, *, exclude=None, extensions=None) -> InputSet:
    """Expand files and folders into the files a batch processes.

    Parameters
    ----------
    inputs : path, URL or iterable of them
        Folders are searched recursively for :data:`meshtool.io.MESH_EXTENSIONS`, sorted;
        a URL folder (``s3://bucket/meshes``) is listed through fsspec. A file given directly
        is kept whatever its extension (a wrong one fails that file, with the reason).
    exclude : path, optional
        The output folder: files under it found in an input folder are not inputs (reruns).
    extensions : tuple of str, optional
        What a folder is searched for (default :data:`meshtool.io.MESH_EXTENSIONS`; verify
        adds the OpenUSD ones).

    Returns
    -------
    InputSet
        Duplicates (the same real file twice) dropped; an input that does not exist is an
        :class:`InputFile` with ``error``; temporary files of atomic writes are skipped; a
        dangling symlink in a folder is kept (it is reported, not silently skipped).
    """
    from ..io import MESH_EXTENSIONS
    exts = MESH_EXTENSIONS if extensions is None else tuple(extensions)
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    given = tuple(_absolute(i) for i in inputs)
    out: list = []
    seen: set = set()
    ex = None if exclude is None or is_url(exclude) else os.path.realpath(exclude) + os.sep
    for item in given:
        if is_url(item):
            from ..io.remote import list_meshes
            root = str(exclude).rstrip("/") + "/" if exclude is not None and is_url(exclude) else None
            for q, rel in list_meshes(item, exts):
                if q not in seen and not (root and q.startswith(root)):
                    seen.add(q)
                    out.append(InputFile(q, Path(rel).as_posix()))
            continue
        p = Path(item)
        if p.is_dir():
            # the output folder inside an input folder: its files are not inputs (reruns)
            skip_out = ex is not None and not (os.path.realpath(p) + os.sep).startswith(ex)
            found = sorted(q for q in p.rglob("*") if q.suffix.lower() in exts
                           and (q.is_file() or (q.is_symlink() and not q.exists()))
                           and not q.name.endswith(".meshtool-tmp")
                           and not (skip_out and (os.path.realpath(q.parent) + os.sep)
                                    .startswith(ex)))
            pairs = [(q, q.relative_to(p).as_posix()) for q in found]
        elif p.exists():
            pairs = [(p, p.name)]
        else:
            key = ("missing", str(p))
            if key not in seen:
                seen.add(key)
                out.append(InputFile(str(p), p.name, f"{p}: {MISSING}"))
            continue
        for q, rel in pairs:
            key = os.path.realpath(q)
            if key in seen:
                continue
            seen.add(key)
            out.append(InputFile(str(q), rel))
    return InputSet(files=tuple(out), given=given)


def collect_inputs(inputs, *, exclude=None) -> list[tuple]:
    """The earlier form of :func:`expand_inputs`: ``(file, relative name)`` pairs.

    Raises
    ------
    BadParameterError
        An input does not exist.
    """
    from ..errors import BadParameterError
    out = []
    for f in expand_inputs(inputs, exclude=exclude).files:
        if f.error is not None:
            raise BadParameterError(MISSING, f.path)
        out.append((f.path if is_url(f.path) else Path(f.path), Path(f.rel)))
    return out


def input_bytes(path) -> int | None:
    """An input's size in bytes (a .gltf with its folder's .bin buffers); None if unknown
    (a URL, a missing file): how the engine orders and groups files."""
    if is_url(path):
        return None
    try:
        size = os.path.getsize(path)
        if str(path).lower().endswith(".gltf"):
            size += sum(q.stat().st_size for q in Path(path).parent.glob("*.bin"))
        return size
    except OSError:
        return None
