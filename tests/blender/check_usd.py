"""Read meshtool's OpenUSD output with Blender's USD importer; prints one JSON line per file.

Usage: python check_usd.py FILE.usd...   (a Python where `import bpy` works, e.g.
.venv-blender/bin/python, see docs/integration.md). docs/integration.md quotes the regions
between "doc:begin NAME" and "doc:end" verbatim (tests/test_integration_readers.py checks it).
"""

import hashlib
import json
import sys

import bpy


# doc:begin blender-usd-flags
def usd_normalize_flags(obj):
    """Per polygon, 1 = renormalize, 0 = may skip, from a mesh imported from meshtool's USD.

    Blender's USD importer turns every uniform primvar into a face attribute of the same
    name, so `meshtool:normalize` (int) is a FACE attribute; the GeomSubsets of the
    `meshtool:normalize` family are not imported (only `materialBind` subsets become
    material slots). None when the mesh has no flags.
    """
    attribute = obj.data.attributes.get("meshtool:normalize")
    if attribute is None or attribute.domain != "FACE":
        return None
    values = [0] * len(obj.data.polygons)
    attribute.data.foreach_get("value", values)
    return values
# doc:end


def _digest(values):
    return hashlib.sha256(bytes(values)).hexdigest()


def describe(path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.usd_import(filepath=path)
    objects = []
    for obj in sorted(bpy.context.scene.objects, key=lambda o: o.name):
        entry = {"object": obj.name, "type": obj.type,
                 "parent": obj.parent.name if obj.parent else None,
                 "matrix_world": [list(row) for row in obj.matrix_world]}
        if obj.type == "MESH":
            mesh = obj.data
            flags = usd_normalize_flags(obj)
            slots = [0] * max(1, len(obj.material_slots))
            for poly in mesh.polygons:
                slots[poly.material_index] += 1
            entry.update({
                "polygons": len(mesh.polygons),
                "vertices": len(mesh.vertices),
                "attributes": {a.name: [a.domain, a.data_type] for a in mesh.attributes
                               if not a.name.startswith(".")},
                "normalize_faces": None if flags is None else sum(flags),
                "normalize_digest": None if flags is None else _digest(flags),
                "uv_layers": [uv.name for uv in mesh.uv_layers],
                "color_attributes": [c.name for c in mesh.color_attributes],
                "slots": [{"material": s.material.name if s.material else None,
                           "polygons": slots[i] if i < len(slots) else 0,
                           "image": next((n.image.name for n in (s.material.node_tree.nodes
                                                                 if s.material and
                                                                 s.material.node_tree else [])
                                          if n.type == "TEX_IMAGE" and n.image), None)}
                          for i, s in enumerate(obj.material_slots)],
                "mesh_properties": sorted(mesh.keys()),
                "object_properties": sorted(obj.keys()),
            })
            eta = mesh.attributes.get("meshtool:eta")
            if eta is not None and eta.domain == "FACE":
                values = [0.0] * len(mesh.polygons)
                eta.data.foreach_get("value", values)
                entry["eta_first"] = values[:8]
        objects.append(entry)
    return {"file": path, "objects": objects}


if __name__ == "__main__":
    for p in sys.argv[1:]:
        print(json.dumps(describe(p)), flush=True)
