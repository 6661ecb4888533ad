"""glTF materials as the bake reads them: metallic-roughness factors, the normalize group's
material clones (split layout), and KHR_texture_transform."""

from __future__ import annotations

import copy

import numpy as np

__all__ = ["CLONE_SUFFIX", "material_infos", "source_material_name", "clone_material",
           "texture_transform", "uv_transform_of"]

#: Name suffix of the normalize group's material clone.
CLONE_SUFFIX = " (meshtool normalize)"


def source_material_name(m: dict) -> str:
    """A material's name, or for the normalize group's clone written by a split bake, the name
    of the material it was cloned from (``extras.meshtool.material``; files written before
    that key: the name without its suffix), so that a scene naming the material means both."""
    name = str(m.get("name") or "")
    ex = m.get("extras")
    mt = ex.get("meshtool") if isinstance(ex, dict) else None
    if not (isinstance(mt, dict) and mt.get("normalize") is True):
        return name
    if "material" in mt:
        return str(mt["material"] or "")
    return name[:-len(CLONE_SUFFIX)] if name.endswith(CLONE_SUFFIX) else name


#: Texture slots of a glTF material: (name, in pbrMetallicRoughness).
TEXTURE_SLOTS = (("baseColorTexture", True), ("metallicRoughnessTexture", True),
                 ("normalTexture", False), ("occlusionTexture", False),
                 ("emissiveTexture", False))


def material_infos(js: dict) -> tuple:
    """Per glTF material: ``{"name", "metallic", "roughness", "base_color"}`` (the
    pbrMetallicRoughness factors, glTF defaults filled in; the name is the source material's
    for a normalize clone), and ``"textures"``, the names of the texture slots it uses (e.g.
    ``("baseColorTexture",)``), where it uses any: the renderers sample none."""
    out = []
    for m in js.get("materials") or []:
        m = m if isinstance(m, dict) else {}
        pbr = m.get("pbrMetallicRoughness") if isinstance(m.get("pbrMetallicRoughness"),
                                                          dict) else {}
        base = pbr.get("baseColorFactor", [1.0, 1.0, 1.0, 1.0])
        info = {"name": source_material_name(m),
                "metallic": float(pbr.get("metallicFactor", 1.0)),
                "roughness": float(pbr.get("roughnessFactor", 1.0)),
                "base_color": [float(c) for c in base]}
        textures = tuple(name for name, in_pbr in TEXTURE_SLOTS
                         if (pbr if in_pbr else m).get(name) is not None)
        if textures:
            info["textures"] = textures
        out.append(info)
    return tuple(out)


def clone_material(materials: list, index, tier: str | None = None) -> dict:
    """The normalize group's clone of material ``index`` (None: the default material).

    ``tier``: the clone of a class's primitives (a bake with classes): ``extras.meshtool``
    also holds ``tier``; a class other than ``exact`` is named ``... (meshtool normalize,
    METHOD)`` so that each class keeps a material of its own (an optimizer that merges
    primitives by material keeps the classes apart).
    """
    suffix = CLONE_SUFFIX if tier in (None, "exact") else f" (meshtool normalize, {tier})"
    if index is None:
        m = {"name": "meshtool normalize (default material)" if tier in (None, "exact")
             else f"meshtool normalize, {tier} (default material)"}
        source = None
    else:
        m = copy.deepcopy(materials[index])
        source = str(m.get("name") or "")
        m["name"] = (m.get("name") or "material") + suffix
    extras = m.get("extras") if isinstance(m.get("extras"), dict) else {}
    mt = {"normalize": True, "material": source}
    if tier is not None:
        mt["tier"] = tier
    m["extras"] = {**extras, "meshtool": mt}
    return m


def texture_transform(texture_info: dict):
    """(3, 3) float64 UV matrix of a textureInfo's KHR_texture_transform (None without one).

    ``uv' = T(offset) R(rotation) S(scale) uv`` as the extension defines it.
    """
    ext = (texture_info.get("extensions") or {}).get("KHR_texture_transform") \
        if isinstance(texture_info, dict) else None
    if not isinstance(ext, dict):
        return None
    ox, oy = (float(x) for x in ext.get("offset", [0.0, 0.0]))
    r = float(ext.get("rotation", 0.0))
    sx, sy = (float(x) for x in ext.get("scale", [1.0, 1.0]))
    t = np.array([[1, 0, ox], [0, 1, oy], [0, 0, 1]], dtype=np.float64)
    rot = np.array([[np.cos(r), np.sin(r), 0], [-np.sin(r), np.cos(r), 0], [0, 0, 1]])
    s = np.array([[sx, 0, 0], [0, sy, 0], [0, 0, 1]], dtype=np.float64)
    return t @ rot @ s


def _texture_infos(obj, out):
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k.endswith("Texture") and isinstance(v, dict) and isinstance(v.get("index"), int):
                out.append(v)
            _texture_infos(v, out)
    elif isinstance(obj, list):
        for v in obj:
            _texture_infos(v, out)
    return out


def uv_transform_of(material: dict | None, texcoord: int):
    """The KHR_texture_transform a material applies to UV set ``texcoord`` (its first texture
    reference that reads that set and has one), as (3, 3) float64, or None.

    Returns
    -------
    (matrix or None, bool)
        The matrix, and whether the material's references to that set disagree (then the
        first is used and the caller says so).
    """
    if not isinstance(material, dict):
        return None, False
    found = []
    for info in _texture_infos(material, []):
        ext = (info.get("extensions") or {}).get("KHR_texture_transform") \
            if isinstance(info.get("extensions"), dict) else None
        tc = info.get("texCoord", 0)
        if isinstance(ext, dict) and "texCoord" in ext:
            tc = ext["texCoord"]
        if tc == texcoord:
            found.append(texture_transform(info))
    mats = [m for m in found if m is not None]
    if not mats:
        return None, False
    first = mats[0]
    differ = any(m is None or not np.allclose(m, first) for m in found)
    return first, differ
