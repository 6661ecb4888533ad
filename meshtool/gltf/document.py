"""The glTF document: the file's JSON as a plain dict, with every buffer's bytes resolved.

Why a dict and not pygltflib's object model: the writer must give back everything it does not
touch exactly as the file had it (materials, extensions, extras of any shape), which a dict
does by construction and an object model only as far as its schema goes; and the object model
is slow. Measured on MetalRoughSpheresNoTextures.glb (a 50 kB JSON chunk), 2 shared cores:
``json.loads`` 37 ms, ``pygltflib.GLTF2.from_json`` 6.2 s (170x), and ``import pygltflib``
0.7-2.3 s. pygltflib stays in the project as an independent reader in the tests.

One document per file, read by :func:`read_document` for the reader, the writer, both
renderers and (JSON only, :func:`read_json`) the memory budget and the bake-record check:
the same file loads and bakes, or is refused by all of them with the same message.
"""

from __future__ import annotations

import base64
import binascii
import json
import os
from dataclasses import dataclass, field

from ..errors import BadFileError, UnsupportedFormatError
from ..resolve import Resolver, read_file_bytes
from .container import glb_json_length, is_glb, split_glb
from .extensions import check_required, undecodable_used

__all__ = ["Document", "read_document", "read_json", "parse_json", "read_record",
           "drop_images", "image_bytes", "MIME_TYPES"]

MIME_TYPES = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg",
              ".ktx2": "image/ktx2", ".webp": "image/webp", ".dds": "image/vnd-ms.dds",
              ".avif": "image/avif"}


@dataclass(eq=False)
class Document:
    """A glTF asset as read.

    Attributes
    ----------
    json : dict
        The JSON document (references refused with ``skip_outside`` already removed).
    buffers : list of bytes or None
        The bytes of each buffer (None: an EXT_meshopt_compression fallback without data).
    path : str
    format : {"gltf", "glb"}
    image_files : dict[int, pathlib.Path]
        Image index -> the file its URI names, resolved inside the asset root (it may be
        missing: then a warning says so and the output keeps the reference).
    warnings : list of str
    dropped : list of str
        References left out (``--skip-outside-resources``), one line each.
    """

    json: dict
    buffers: list
    path: str
    format: str = "gltf"
    image_files: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    dropped: list = field(default_factory=list)

    def buffer(self, index: int) -> bytes:
        """The bytes of buffer ``index``.

        Raises
        ------
        BadFileError
            No such buffer.
        UnsupportedFormatError
            An EXT_meshopt_compression fallback buffer without data.
        """
        if not isinstance(index, int) or isinstance(index, bool) or \
                not 0 <= index < len(self.buffers):
            raise BadFileError(f"buffer {index!r} does not exist ({len(self.buffers)} buffers)",
                               self.path)
        if self.buffers[index] is None:
            raise UnsupportedFormatError(f"buffer {index} is an EXT_meshopt_compression "
                                         "fallback without data; meshtool cannot decode "
                                         "meshopt", self.path)
        return self.buffers[index]

    def items(self, key: str) -> list:
        """``json[key]`` as a list ([] when absent or not a list)."""
        v = self.json.get(key)
        return v if isinstance(v, list) else []


def parse_json(data: bytes, path=None) -> tuple[dict, bytes | None]:
    """The validated JSON dict and BIN chunk (GLB) of a .gltf/.glb file's bytes.

    Raises
    ------
    BadFileError
        Not glTF, truncated GLB, bad JSON, no ``asset``, a version other than 2.
    UnsupportedFormatError
        A required extension meshtool cannot decode (:func:`~.extensions.check_required`).
    """
    blob = None
    if is_glb(data):
        text, blob = split_glb(data, path)
    else:
        text = data
    try:
        doc = json.loads(bytes(text).decode("utf-8-sig"))
    except UnicodeDecodeError:
        raise BadFileError("not a glTF file (neither GLB nor UTF-8 JSON)", path) from None
    except (ValueError, RecursionError) as err:
        raise BadFileError(f"glTF JSON is invalid ({err})", path) from None
    if not isinstance(doc, dict) or not isinstance(doc.get("asset"), dict):
        raise BadFileError("not a glTF file (no 'asset' object in the JSON)", path)
    version = str(doc["asset"].get("version", ""))
    if not version.startswith("2"):
        raise BadFileError(f"glTF version {version or '?'} is not supported (glTF 2.0 only)",
                           path)
    check_required(doc, path)
    return doc, blob


def read_json(path, *, max_bytes: int = 1 << 28) -> dict:
    """The validated JSON of a .gltf/.glb file, without resolving buffers or images.

    A GLB's JSON chunk is read on its own (the binary chunk is not read), a .gltf up to
    ``max_bytes``.

    Raises
    ------
    BadFileError, UnsupportedFormatError
        As :func:`parse_json`.
    """
    p = os.fspath(path)
    try:
        with open(p, "rb") as fh:
            head = fh.read(20)
            n = glb_json_length(head)
            if n is None:
                data = head + fh.read(max_bytes)
            else:
                js = fh.read(min(n, max_bytes))
                if len(js) < n:
                    raise BadFileError(f"GLB JSON chunk truncated: declares {n} bytes", p)
                data = None
    except OSError as err:
        raise BadFileError(f"cannot read file ({err.strerror or err})", p) from err
    if data is None:
        return parse_json(js, p)[0]
    if is_glb(data):
        raise BadFileError("GLB first chunk is not JSON", p)
    return parse_json(data, p)[0]


def read_record(path) -> dict | None:
    """The bake record (``asset.extras.meshtool``) of a glTF/GLB written by meshtool, or None."""
    try:
        rec = read_json(path)["asset"]["extras"]["meshtool"]
    except (BadFileError, KeyError, TypeError):
        return None
    return rec if isinstance(rec, dict) else None


def read_document(path, *, resolver: Resolver | None = None) -> Document:
    """Parse a .gltf/.glb file and resolve its buffers and images.

    Parameters
    ----------
    path : str or PathLike
    resolver : Resolver, optional
        Where external files may come from (default: the file's own folder, refusing the
        rest); see :mod:`meshtool.resolve`.

    Returns
    -------
    Document

    Raises
    ------
    BadFileError
        See :func:`parse_json`; a missing or short buffer file, bad base64, a buffer or (by
        default) an image outside the asset folder.
    UnsupportedFormatError
        A required extension meshtool cannot decode.
    """
    p = os.fspath(path)
    js, blob = parse_json(read_file_bytes(p), p)
    resolver = resolver or Resolver(p)
    doc = Document(json=js, buffers=[], path=p, format="glb" if p.lower().endswith(".glb")
                   else "gltf")
    doc.buffers = _buffers(js, blob, resolver, p, doc.warnings)
    drop = set()
    for i, img in enumerate(doc.items("images")):
        uri = img.get("uri") if isinstance(img, dict) else None
        if not isinstance(uri, str) or uri.startswith("data:"):
            continue
        f = resolver.resolve(uri, f"image {i}")
        if f is None:
            drop.add(i)
        else:
            doc.image_files[i] = f
    doc.dropped.extend(resolver.dropped)
    resolver.dropped.clear()
    if drop:
        n_images = len(doc.items("images"))
        doc.dropped.extend(drop_images(js, drop))
        remap = {old: new for new, old in enumerate(i for i in range(n_images) if i not in drop)}
        doc.image_files = {remap[i]: f for i, f in doc.image_files.items()}
    for ext in undecodable_used(js):
        doc.warnings.append(f"extension {ext} is used but not required: read the "
                            "uncompressed / non-instanced fallback data")
    return doc


def _buffers(js, blob, resolver, path, warnings):
    out = []
    bufs = js.get("buffers") if isinstance(js.get("buffers"), list) else []
    for i, buf in enumerate(bufs):
        if not isinstance(buf, dict):
            raise BadFileError(f"buffer {i} is not an object", path)
        n = buf.get("byteLength")
        if not isinstance(n, int) or isinstance(n, bool) or n < 0:
            raise BadFileError(f"buffer {i} has no valid byteLength", path)
        uri = buf.get("uri")
        if uri is None:
            if i == 0 and blob is not None:
                if len(blob) < n:
                    raise BadFileError(f"GLB binary chunk holds {len(blob)} bytes, buffer 0 "
                                       f"declares byteLength {n}", path)
                if len(blob) > n + 3:
                    warnings.append(f"GLB binary chunk has {len(blob) - n} bytes more than "
                                    "buffer 0's byteLength")
                out.append(bytes(blob[:n]))
            elif "EXT_meshopt_compression" in (buf.get("extensions") or {}):
                out.append(None)
            else:
                raise BadFileError(f"buffer {i} has no uri and the file has no GLB binary "
                                   "chunk", path)
            continue
        if not isinstance(uri, str):
            raise BadFileError(f"buffer {i} uri is not a string", path)
        if uri.startswith("data:"):
            head, sep, payload = uri.partition(",")
            if not sep or not head.endswith(";base64"):
                raise BadFileError(f"buffer {i} data URI is not base64", path)
            try:
                got = base64.b64decode(payload, validate=True)
            except (binascii.Error, ValueError):
                raise BadFileError(f"buffer {i} data URI holds invalid base64", path) from None
            where = "data URI"
        else:
            got = resolver.read(uri, f"buffer {i}", required=True)
            where = f"file {uri!r}"
        if len(got) != n:
            raise BadFileError(f"buffer {i} {where} holds {len(got)} bytes, its byteLength is "
                               f"{n}", path)
        out.append(got)
    return out


def image_bytes(doc: Document, index: int) -> bytes | None:
    """The bytes of image ``index``'s external file (None when it has none or it is missing)."""
    f = doc.image_files.get(index)
    if f is None or not f.is_file():
        return None
    return f.read_bytes()


def drop_images(js: dict, drop: set) -> list:
    """Remove images from a glTF JSON dict and everything that refers to them only.

    Textures whose every source (``source`` and the sources of texture extensions such as
    KHR_texture_basisu) is removed go too, and so do the texture references (any
    ``...Texture`` object with an ``index``) in materials; the rest is renumbered.

    Returns
    -------
    list of str
        One line per removed texture reference (the images themselves are listed by the
        resolver).
    """
    images = js.get("images") or []
    keep = [i for i in range(len(images)) if i not in drop]
    img_new = {old: new for new, old in enumerate(keep)}
    js["images"] = [images[i] for i in keep]
    if not js["images"]:
        del js["images"]
    textures = js.get("textures") or []
    drop_tex = set()
    for t, tex in enumerate(textures):
        if not isinstance(tex, dict):
            continue
        slots = [tex] + [e for e in (tex.get("extensions") or {}).values() if isinstance(e, dict)]
        left = 0
        for slot in slots:
            s = slot.get("source")
            if isinstance(s, int):
                if s in img_new:
                    slot["source"] = img_new[s]
                    left += 1
                else:
                    del slot["source"]
        if left == 0:
            drop_tex.add(t)
    out = []
    if drop_tex:
        tkeep = [t for t in range(len(textures)) if t not in drop_tex]
        tex_new = {old: new for new, old in enumerate(tkeep)}
        js["textures"] = [textures[t] for t in tkeep]
        if not js["textures"]:
            del js["textures"]

        def walk(obj, where):
            if isinstance(obj, dict):
                for k in list(obj):
                    v = obj[k]
                    if k.endswith("Texture") and isinstance(v, dict) and \
                            isinstance(v.get("index"), int):
                        if v["index"] in tex_new:
                            v["index"] = tex_new[v["index"]]
                        else:
                            out.append(f"{where} {k} (its image was skipped)")
                            del obj[k]
                            continue
                    walk(v, where)
            elif isinstance(obj, list):
                for v in obj:
                    walk(v, where)

        for m, mat in enumerate(js.get("materials") or []):
            walk(mat, f"material {m}")
    return out
