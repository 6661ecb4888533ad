"""Read meshtool's split layout with Blender (the `bpy` module); prints one JSON line per file.

Usage: python check_split.py FILE.glb...   (a Python where `import bpy` works, e.g.
.venv-blender/bin/python, see docs/integration.md). docs/integration.md quotes the regions
between "doc:begin NAME" and "doc:end" verbatim (tests/test_integration_readers.py checks it).
"""

import json
import sys

import bpy


def _plain(value):
    """ID properties (extras) as plain JSON values."""
    if hasattr(value, "to_dict"):
        return value.to_dict()
    if hasattr(value, "to_list"):
        return value.to_list()
    return value


# doc:begin blender-skip-faces
def is_normalize_material(material):
    """meshtool's clone: the material of the faces that must renormalize."""
    flags = material.get("meshtool") if material is not None else None
    return flags is not None and bool(flags.get("normalize"))


def skip_faces(obj):
    """Polygon indices of a mesh object imported from a split-layout glTF that may skip.

    The importer makes one material slot per glTF material of the mesh's primitives (the
    primitive extras are not imported); the faces of the normalize groups are those whose slot
    holds a clone, `material["meshtool"]["normalize"]` true. The mesh-level record is
    `obj.data["meshtool"]` (schema, layout, counts per source primitive).
    """
    record = obj.data.get("meshtool")
    if record is None or record.get("layout") != "split":
        return []                 # not baked, or the portable layout: see below
    normalize_slots = {i for i, slot in enumerate(obj.material_slots)
                       if is_normalize_material(slot.material)}
    return [p.index for p in obj.data.polygons if p.material_index not in normalize_slots]
# doc:end


# doc:begin blender-portable
def portable_normalize_faces(obj):
    """Portable layout: polygon indices whose vertices carry _NORMALIZE = 1 (a point attribute)."""
    attribute = obj.data.attributes.get("_NORMALIZE")
    if attribute is None:
        return None
    values = [d.value for d in attribute.data]
    return [p.index for p in obj.data.polygons if values[p.vertices[0]] == 1.0]
# doc:end


def describe(path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=path)
    objects = []
    for obj in sorted(bpy.context.scene.objects, key=lambda o: o.name):
        if obj.type != "MESH":
            continue
        mesh = obj.data
        per_slot = [0] * max(1, len(obj.material_slots))
        for poly in mesh.polygons:
            per_slot[poly.material_index] += 1
        record = _plain(mesh.get("meshtool"))
        objects.append({
            "object": obj.name,
            "mesh": mesh.name,
            "polygons": len(mesh.polygons),
            "vertices": len(mesh.vertices),
            "record": None if record is None else {
                "schema": record.get("schema"), "layout": record.get("layout"),
                "primitives": [{k: p.get(k) for k in ("source_primitive", "faces",
                                                      "faces_normalize", "faces_skip")}
                               for p in record.get("primitives", [])]},
            "mesh_properties": sorted(mesh.keys()),
            "slots": [{"material": s.material.name if s.material else None,
                       "properties": sorted(s.material.keys()) if s.material else [],
                       "meshtool": _plain(s.material.get("meshtool")) if s.material else None,
                       "polygons": per_slot[i]}
                      for i, s in enumerate(obj.material_slots)],
            "skip_faces": len(skip_faces(obj)),
            "portable_normalize_faces": (None if portable_normalize_faces(obj) is None
                                         else len(portable_normalize_faces(obj))),
            "attributes": sorted(a.name for a in mesh.attributes if not a.name.startswith(".")),
        })
    return {"file": path, "blender": bpy.app.version_string, "objects": objects}


if __name__ == "__main__":
    for path in sys.argv[1:]:
        print(json.dumps(describe(path)), flush=True)
