"""The GLB container (glTF 2.0 section 4.4): parse and write, in one place.

A GLB is a 12-byte header (magic ``glTF``, version 2, total length), a JSON chunk (padded
with spaces to 4 bytes) and an optional BIN chunk (padded with zeros). Every reader and
writer of meshtool goes through :func:`split_glb` and :func:`glb_bytes`.
"""

from __future__ import annotations

import struct

from ..errors import BadFileError

__all__ = ["GLB_MAGIC", "CHUNK_JSON", "CHUNK_BIN", "is_glb", "split_glb", "glb_bytes",
           "glb_json_length"]

GLB_MAGIC = b"glTF"
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942


def is_glb(data: bytes) -> bool:
    """Whether ``data`` starts with the GLB magic."""
    return data[:4] == GLB_MAGIC


def split_glb(data: bytes, path=None) -> tuple[bytes, bytes | None]:
    """The JSON chunk and the first BIN chunk (or None) of a GLB container, validated.

    Parameters
    ----------
    data : bytes
        The whole file.
    path : str, optional
        Named in errors.

    Returns
    -------
    (json bytes without padding, BIN bytes or None)

    Raises
    ------
    BadFileError
        Truncated header or chunk, a version other than 2, a length that disagrees with the
        file, or no JSON chunk first.
    """
    if len(data) < 12:
        raise BadFileError(f"GLB truncated: {len(data)} bytes, the header needs 12", path)
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    if magic != GLB_MAGIC:
        raise BadFileError("not a GLB file (bad magic)", path)
    if version != 2:
        raise BadFileError(f"GLB version {version} is not supported (glTF 2.0 only)", path)
    if length != len(data):
        what = "truncated" if length > len(data) else "has trailing bytes"
        raise BadFileError(f"GLB {what}: header declares {length} bytes, the file has "
                           f"{len(data)}", path)
    pos, index = 12, 0
    js = blob = None
    while pos < length:
        if pos + 8 > length:
            raise BadFileError(f"GLB chunk {index} header truncated at byte {pos}", path)
        clen, ctype = struct.unpack_from("<II", data, pos)
        pos += 8
        if pos + clen > length:
            raise BadFileError(f"GLB chunk {index} truncated: declares {clen} bytes, "
                               f"{length - pos} left", path)
        chunk = data[pos:pos + clen]
        if index == 0:
            if ctype != CHUNK_JSON:
                raise BadFileError("GLB first chunk is not JSON", path)
            js = bytes(chunk).rstrip(b"\x00 \t\r\n")
        elif ctype == CHUNK_BIN and blob is None:
            blob = chunk
        pos += clen
        index += 1
    if js is None:
        raise BadFileError("GLB has no JSON chunk", path)
    return js, blob


def glb_json_length(head: bytes) -> int | None:
    """The JSON chunk length from the first 20 bytes of a GLB (None when they are not a GLB
    header followed by a JSON chunk header): for readers that look at the JSON only."""
    if len(head) < 20 or head[:4] != GLB_MAGIC:
        return None
    clen, ctype = struct.unpack_from("<II", head, 12)
    return clen if ctype == CHUNK_JSON else None


def glb_bytes(json_bytes: bytes, blob: bytes | None, *, align: int = 4) -> list:
    """The pieces of a GLB file (header, JSON chunk, BIN chunk), to be written in order.

    Parameters
    ----------
    json_bytes : bytes
        UTF-8 JSON; padded here with spaces so that the BIN chunk starts on ``align`` bytes.
    blob : bytes or None
        The BIN chunk; padded here with zeros to ``align`` bytes. None or empty: no BIN chunk.
    align : {4, 8}
        4 (glTF) or 8 (EXT_structural_metadata: chunks end on 8-byte boundaries of the file).

    Returns
    -------
    list of bytes
    """
    js = bytes(json_bytes) + b" " * (-(20 + len(json_bytes)) % align)
    parts = [None, struct.pack("<II", len(js), CHUNK_JSON), js]
    if blob:
        pad = b"\0" * (-len(blob) % align)
        parts += [struct.pack("<II", len(blob) + len(pad), CHUNK_BIN), blob, pad]
    total = 12 + sum(len(p) for p in parts[1:])
    parts[0] = struct.pack("<4sII", GLB_MAGIC, 2, total)
    return [p for p in parts if p]
