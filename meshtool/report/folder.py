"""The report folder: ``index.html``, ``report.json`` and the pictures in ``img/``.

Picture files are named by what they show and by their content,
``img/{what}-{sha256[:16]}.png`` (``img/library-skip-...``, ``img/m12-suzanne-flags-...``), so:

- pictures are written (atomically) before the page that links them, and the pictures no
  page links any more are removed after it: at every moment the page on disk links only files
  that exist, and a finished run leaves no picture of a previous one;
- a picture whose bytes did not change keeps its name and is not written again;
- links are relative: the folder works where it is copied or moved.

Only files named that way (and meshtool's temporary files) are ever removed from ``img/``.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

from ..io.atomic import remove_stale_temps
from .atomic import write_bytes_atomic, write_json_atomic, write_text_atomic
from .html import Picture

__all__ = ["IMG_DIR", "picture_name", "link_pictures", "write_folder", "FolderFiles"]

#: The pictures' folder, relative to the page.
IMG_DIR = "img"
#: Names of the pictures meshtool writes (and so may remove).
PICTURE_NAME = re.compile(r"^[a-z0-9][a-z0-9_-]*-[0-9a-f]{16}\.png$")


def _slug(text: str, limit: int = 40) -> str:
    """Lower-case letters, digits and single dashes: ``"Fox.glb"`` -> ``"fox-glb"``."""
    return re.sub(r"[^a-z0-9]+", "-", str(text).lower()).strip("-")[:limit].strip("-") or "x"


def picture_name(what: str, png: bytes) -> str:
    """``img/{slug(what)}-{sha256(png)[:16]}.png``, relative to the page."""
    return f"{IMG_DIR}/{_slug(what, 64)}-{hashlib.sha256(png).hexdigest()[:16]}.png"


def link_pictures(doc: dict, figures: dict, images: dict):
    """Names for every picture of the page.

    Parameters
    ----------
    doc : dict
        The report document (mesh ids and names).
    figures : dict[str, bytes]
        Library plots by kind.
    images : dict[str, dict[str, bytes]]
        Per mesh id, its pictures by kind.

    Returns
    -------
    figures, images : the same dicts with :class:`~meshtool.report.html.Picture` values
    files : dict[str, bytes]
        The PNG bytes by path relative to the page (what :func:`write_folder` writes); equal
        pictures share one file, named after the first.
    """
    files: dict[str, bytes] = {}
    by_content: dict[bytes, str] = {}

    def link(what, png):
        # the same bytes twice (an adaptive image equal to the reference): one file
        src = by_content.setdefault(hashlib.sha256(png).digest(), picture_name(what, png))
        files[src] = png
        return Picture.of_png(src, png)

    names = {m["id"]: m["name"] for m in doc["meshes"]}
    linked_figures = {k: link(f"library-{k}", v) for k, v in figures.items()}
    linked_images = {}
    for mid, kinds in images.items():
        stem = _slug(Path(names.get(mid, "")).stem or mid, 32)
        linked_images[mid] = {k: link(f"{mid}-{stem}-{k}", v) for k, v in kinds.items()}
    return linked_figures, linked_images, files


@dataclass(frozen=True)
class FolderFiles:
    """What :func:`write_folder` left in the folder (paths), and what it removed."""

    html_path: Path
    json_path: Path
    pictures: tuple = ()
    removed: tuple = ()


def write_folder(out_dir, doc: dict, page: str, files: dict) -> FolderFiles:
    """Write the pictures, then ``report.json`` and ``index.html``, then remove the pictures of
    ``img/`` that the new page does not link (module doc).

    Raises
    ------
    OSError
        With ``filename`` set to the file that could not be written (the caller names it).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    pictures = []
    for rel, data in files.items():
        path = out_dir / rel
        try:
            unchanged = path.is_file() and path.read_bytes() == data
        except OSError:
            unchanged = False
        if not unchanged:
            _with_name(write_bytes_atomic, path, data)
        pictures.append(path)
    json_path = _with_name(write_json_atomic, out_dir / "report.json", doc, compact=True)
    html_path = _with_name(write_text_atomic, out_dir / "index.html", page)
    removed = []
    img = out_dir / IMG_DIR
    if img.is_dir():
        keep = {Path(rel).name for rel in files}
        for p in sorted(img.iterdir()):
            if PICTURE_NAME.match(p.name) and p.name not in keep and p.is_file():
                p.unlink()
                removed.append(p)
        remove_stale_temps(img)
        if not files and not any(img.iterdir()):
            img.rmdir()
    return FolderFiles(html_path=html_path, json_path=json_path, pictures=tuple(pictures),
                       removed=tuple(removed))


def _with_name(write, path: Path, *args, **kwargs) -> Path:
    """``write(path, ...)``; an OSError without a file name gets ``path``."""
    try:
        return write(path, *args, **kwargs)
    except OSError as exc:
        if exc.filename is None:
            exc.filename = str(path)
        raise
