"""The one extension policy: which ``extensionsRequired`` meshtool reads and bakes.

A required extension that is not in :data:`DECODABLE_REQUIRED` refuses the file, in every
command and in the API, with the message of :func:`check_required`. The list is explicit (no
prefixes): an extension is added once meshtool has been checked to keep the geometry it reads
right and to write the extension's data back unchanged.
"""

from __future__ import annotations

from ..errors import UnsupportedFormatError

__all__ = ["DECODABLE_REQUIRED", "UNDECODABLE", "check_required", "undecodable_used"]

#: Required extensions that do not change the geometry meshtool reads (materials, textures,
#: lights, metadata) or that it decodes itself (KHR_mesh_quantization). Written back unchanged.
DECODABLE_REQUIRED = frozenset({
    "KHR_mesh_quantization",
    "KHR_texture_transform", "KHR_texture_basisu", "EXT_texture_webp", "EXT_texture_avif",
    "MSFT_texture_dds",
    "KHR_materials_emissive_strength", "KHR_materials_sheen", "KHR_materials_clearcoat",
    "KHR_materials_transmission", "KHR_materials_volume", "KHR_materials_ior",
    "KHR_materials_specular", "KHR_materials_unlit", "KHR_materials_variants",
    "KHR_materials_iridescence", "KHR_materials_anisotropy", "KHR_materials_dispersion",
    "KHR_materials_diffuse_transmission", "KHR_materials_pbrSpecularGlossiness",
    "KHR_lights_punctual", "EXT_lights_image_based", "KHR_xmp", "KHR_xmp_json_ld",
    "KHR_animation_pointer",
})

#: Extensions that replace geometry with data meshtool cannot decode (compression, GPU
#: instancing). Required: the file is refused. Only used: their uncompressed fallback is read.
UNDECODABLE = ("KHR_draco_mesh_compression", "EXT_meshopt_compression",
               "KHR_meshopt_compression", "EXT_mesh_gpu_instancing")


def check_required(doc: dict, path=None) -> None:
    """Refuse a document that requires an extension meshtool cannot decode.

    Raises
    ------
    UnsupportedFormatError
        ``"PATH: the file requires glTF extension NAME, which meshtool cannot decode"``.
    """
    for ext in doc.get("extensionsRequired") or []:
        if ext not in DECODABLE_REQUIRED:
            raise UnsupportedFormatError(f"the file requires glTF extension {ext}, which "
                                         "meshtool cannot decode", path)


def undecodable_used(doc: dict) -> list:
    """Extensions of :data:`UNDECODABLE` the document uses without requiring them (sorted)."""
    used = set(doc.get("extensionsUsed") or [])
    return sorted(used & set(UNDECODABLE))
