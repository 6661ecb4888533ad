"""Files written next to an output: a .gltf's textures, a PLY's ``TextureFile`` images.

A companion's name is the input's reference made safe: a relative path that stays inside the
output's folder (``..``, absolute parts and drive letters removed), so that a path never
reaches an output unresolved and an output never writes outside its folder.
"""

from __future__ import annotations

import os
import posixpath
import re
from pathlib import Path

from ..errors import BadParameterError
from .atomic import atomic_write_bytes

__all__ = ["companion_name", "image_name", "write_companions"]

_EXT = {"image/png": ".png", "image/jpeg": ".jpg", "image/ktx2": ".ktx2", "image/webp": ".webp",
        "image/vnd-ms.dds": ".dds", "image/avif": ".avif"}


def companion_name(reference: str, taken: dict, data: bytes | None = None) -> str:
    """A safe relative name (POSIX separators) for a companion file.

    Parameters
    ----------
    reference : str
        The input's reference (a glTF URI, percent-decoded; an ``mtl`` map path; a PLY
        ``TextureFile``).
    taken : dict[str, bytes or None]
        Names given so far -> their content; a name with other content gets a ``-N`` suffix.
    data : bytes, optional
        The file's content (two references to the same bytes share one name).
    """
    ref = str(reference).replace("\\", "/")
    ref = re.sub(r"^[A-Za-z]:", "", ref)
    parts = [q for q in posixpath.normpath("/" + ref).split("/") if q not in ("", ".", "..")]
    name = "/".join(parts) or "texture"
    stem, ext = posixpath.splitext(name)
    k = 1
    while name in taken and taken[name] != data:
        name = f"{stem}-{k}{ext}"
        k += 1
    taken[name] = data
    return name


def image_name(image, stem: str, taken: dict, data: bytes | None) -> str:
    """The companion name of an :class:`~meshtool.asset.Image`: its reference for an image
    that has a file, else (embedded bytes) ``STEM_NAME.EXT`` after the output's stem, so
    that outputs in one folder do not collide."""
    if image.path is not None or image.data is None:
        return companion_name(image.name, taken, data)
    name = posixpath.basename(str(image.name).replace("\\", "/")) or "image"
    if not posixpath.splitext(name)[1]:
        name += _EXT.get(image.mime or "", ".png")
    return companion_name(f"{stem}_{name}", taken, data)


def write_companions(items, folder) -> list:
    """Write ``(name, bytes)`` pairs under ``folder`` atomically.

    An existing file with the same bytes is kept as it is; one with other bytes is not
    overwritten (another output's texture of that name): BadParameterError.

    Returns
    -------
    list of (path str, size)
    """
    out = []
    folder = Path(folder)
    for name, data in items:
        dst = folder / name
        if dst.exists():
            try:
                same = dst.is_file() and dst.read_bytes() == data
            except OSError:
                same = False
            if not same:
                raise BadParameterError(f"resource {dst} exists with other content; not "
                                        "overwriting it", dst)
        else:
            atomic_write_bytes(dst, data)
        out.append((os.fspath(dst), len(data)))
    return out
