"""A glTF whose material takes its colour from a texture (tests of the renderer and report)."""

from __future__ import annotations

import numpy as np

from meshtool.render.images import write_png


def textured_glb(path, *, metallic=None, base=None, texture=True, name="Painted"):
    """An icosphere GLB whose one material takes its base colour from a texture (a PNG next to
    it), with the given factors (None: glTF's defaults, metallic 1 and base colour 1)."""
    import pygltflib
    import trimesh
    s = trimesh.creation.icosphere(subdivisions=2)
    g = pygltflib.GLTF2().load_from_bytes(trimesh.exchange.gltf.export_glb(trimesh.Scene(s)))
    pbr = pygltflib.PbrMetallicRoughness(metallicFactor=metallic, baseColorFactor=base)
    if texture:
        write_png(path.parent / "tex.png", np.full((2, 2, 3), 200, np.uint8))
        g.images = [pygltflib.Image(uri="tex.png")]
        g.samplers = [pygltflib.Sampler()]
        g.textures = [pygltflib.Texture(source=0, sampler=0)]
        pbr.baseColorTexture = pygltflib.TextureInfo(index=0)
    g.materials = [pygltflib.Material(name=name, pbrMetallicRoughness=pbr)]
    g.meshes[0].primitives[0].material = 0
    g.save(str(path))
    return path
