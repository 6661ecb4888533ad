"""A small program that uses the public API as the README does; mypy checks it (tests/test_api.py)."""

from __future__ import annotations

import numpy as np

import meshtool
from meshtool.batch import FileResult

mesh: meshtool.Mesh = meshtool.load("data/default.ply", normals="auto", crease_angle_deg="auto")
crit = meshtool.face_criteria(mesh.corner_normals, shininess=32)
assert crit.eta is not None      # fields not asked for (criteria=...) are None
eta: np.ndarray = crit.eta
result: meshtool.BakeResult = meshtool.bake(mesh, criterion="eta", threshold=0.005)
flags: np.ndarray = result.normalize
rate: float = result.stats.skip_rate
meshtool.save(mesh, result, "out/default.ply")
scene = meshtool.load_scene("lights.toml")
meshtool.bake(mesh, scene=scene)
results: list[FileResult] = meshtool.bake_files(["assets/"], "baked/", jobs=2)
statuses: list[str] = [r.status for r in results]
stats = meshtool.lod_statistics_files(["assets/"], jobs=1, ratios=(0.5,), refine=())
report = meshtool.write_report(["assets/"], "report/", jobs=2)
image: np.ndarray = meshtool.render_image(mesh, size=(64, 64))
check: meshtool.VerifyRecord = meshtool.verify("out/default.ply", threshold=0.005)
unsafe: int = check.unsafe
quantized = meshtool.bake(mesh, normal_bits=8)
