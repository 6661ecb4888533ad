"""Blender import -> export for the survival matrix (:mod:`meshtool.downstream.steps`):
``python blender.py IN OUT_DIR`` in a Python where ``import bpy`` works (.venv-blender/bin/python).
Imports IN (glTF/GLB, PLY or USD) with Blender's importer, default options, and exports it
with default options as OUT_DIR/blender.glb, blender.ply and blender.usdc; prints one JSON
line of what it wrote. Not imported by meshtool: a script run by Blender's Python."""

import json
import os
import sys

import bpy


def main(src, out):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    ext = os.path.splitext(src)[1].lower()
    if ext in (".gltf", ".glb"):
        bpy.ops.import_scene.gltf(filepath=src)
    elif ext == ".ply":
        bpy.ops.wm.ply_import(filepath=src)
    else:
        bpy.ops.wm.usd_import(filepath=src)
    os.makedirs(out, exist_ok=True)
    written, errors = {}, {}
    for name, export in (("blender.glb", lambda p: bpy.ops.export_scene.gltf(filepath=p)),
                         ("blender.ply", lambda p: bpy.ops.wm.ply_export(filepath=p)),
                         ("blender.usdc", lambda p: bpy.ops.wm.usd_export(filepath=p))):
        path = os.path.join(out, name)
        try:
            export(path)
            written[name] = path
        except Exception as exc:  # noqa: BLE001 - one exporter failing is a cell, not a crash
            errors[name] = str(exc).splitlines()[0][:200]
    print(json.dumps({"file": src, "written": written, "errors": errors}))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
