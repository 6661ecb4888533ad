"""Wavefront MTL material libraries -> neutral PBR-ish :class:`~meshtool.asset.Material` records.

Read: ``newmtl``, ``Kd`` (base colour), ``d`` (alpha; ``Tr`` is kept in ``source`` only:
exporters disagree on whether ``Tr 1`` means opaque or clear), ``Ke`` (emissive), ``Ns``
(Phong exponent -> roughness ``(2 / (Ns + 2)) ** 0.25``, the Blinn-Phong / GGX match
``alpha = sqrt(2 / (n + 2))``, ``roughness = sqrt(alpha)``), the PBR extension ``Pr`` / ``Pm``
(roughness / metallic, used as given), and texture maps ``map_Kd`` (base colour), ``map_Ks``
(specular), ``map_Ke`` (emissive), ``map_d`` (alpha), ``map_Bump`` / ``bump`` / ``norm``
(normal), ``map_Pr`` / ``map_Pm`` (roughness / metallic). Map options (``-s``, ``-o``,
``-bm`` ...) are skipped; the rest of the line is the file name, resolved inside the asset
root relative to the MTL file (:mod:`meshtool.resolve`). Every statement is kept in
``Material.source``.
"""

from __future__ import annotations

import posixpath

from ..asset import Image, Material, TextureRef
from .base import decode_text, is_number

__all__ = ["parse_mtl", "MAP_SLOTS"]

#: MTL map statement -> texture slot.
MAP_SLOTS = {"map_kd": "base_color", "map_ks": "specular", "map_ke": "emissive",
             "map_d": "alpha", "map_bump": "normal", "bump": "normal", "norm": "normal",
             "map_pr": "roughness", "map_pm": "metallic"}
#: Map options and how many values follow each.
_OPTION_ARGS = {"-blendu": 1, "-blendv": 1, "-bm": 1, "-boost": 1, "-cc": 1, "-clamp": 1,
                "-imfchan": 1, "-mm": 2, "-o": 3, "-s": 3, "-t": 3, "-texres": 1, "-type": 1}


def _map_file(args: list) -> str:
    i = 0
    while i < len(args) and args[i].lower() in _OPTION_ARGS:
        n = _OPTION_ARGS[args[i].lower()]
        i += 1
        # -o / -s / -t take 1 to 3 numbers
        while n and i < len(args) and is_number(args[i]):
            i += 1
            n -= 1
    return " ".join(args[i:])


def _floats(args, n, default):
    try:
        vals = [float(x) for x in args[:n]]
    except ValueError:
        return default
    if len(vals) == 1 and n == 3:
        vals = vals * 3
    return tuple(vals) if len(vals) == n else default


def parse_mtl(data: bytes, ref: str, resolver, images: list, warnings: list) -> list:
    """Materials of one MTL file.

    Parameters
    ----------
    data : bytes
    ref : str
        The ``mtllib`` reference (its folder is where map files are looked for).
    resolver : meshtool.resolve.Resolver
    images : list of Image
        Appended to; a :class:`TextureRef` indexes it.
    warnings : list of str

    Returns
    -------
    list of Material
    """
    text = decode_text(data, ref, warnings)
    folder = posixpath.dirname(ref.replace("\\", "/"))
    out = []
    cur = None

    def finish():
        if cur is None:
            return
        src = cur["source"]
        kd = _floats(src.get("Kd", []), 3, (0.8, 0.8, 0.8))
        alpha = _floats(src.get("d", []), 1, (1.0,))[0]
        ns = _floats(src.get("Ns", []), 1, (None,))[0]
        rough = _floats(src.get("Pr", []), 1, (None,))[0]
        if rough is None:
            rough = 1.0 if ns is None or ns < 0 else (2.0 / (ns + 2.0)) ** 0.25
        metal = _floats(src.get("Pm", []), 1, (0.0,))[0]
        out.append(Material(name=cur["name"], base_color=(*kd, alpha),
                            metallic=min(max(metal, 0.0), 1.0),
                            roughness=min(max(rough, 0.0), 1.0),
                            emissive=_floats(src.get("Ke", []), 3, (0.0, 0.0, 0.0)),
                            textures=dict(cur["textures"]), source=dict(src)))

    for line in text.splitlines():
        tok = line.strip().split()
        if not tok or tok[0].startswith("#"):
            continue
        key, args = tok[0], tok[1:]
        if key == "newmtl":
            finish()
            cur = {"name": " ".join(args), "source": {}, "textures": {}}
            continue
        if cur is None:
            continue
        cur["source"][key] = args
        slot = MAP_SLOTS.get(key.lower())
        if slot is None:
            continue
        name = _map_file(args)
        if not name:
            continue
        full = posixpath.normpath(posixpath.join(folder, name.replace("\\", "/"))) \
            if folder else name.replace("\\", "/")
        known = next((i for i, im in enumerate(images) if im.name == full), None)
        if known is None:
            f = resolver.resolve(full, f"material {cur['name']!r} {key}", decoded=True)
            if f is None:
                continue                       # refused and skipped: listed by the resolver
            if not f.is_file():
                warnings.append(f"material {cur['name']!r} {key} file {name!r} not found")
            images.append(Image(name=full, path=f))
            known = len(images) - 1
        cur["textures"][slot] = TextureRef(known)
    finish()
    return out
