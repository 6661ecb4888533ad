"""One truth: for the same file and parameters, info, bake, lod's original level, report's
original level and ``render --flags compute`` give bit-identical flags (issue 14, item 2).

Every command reports the digest of its per-face flags (:func:`meshtool.guard.flags_digest`);
the bake's are read back from the file it wrote. Every shared mesh is checked (the default
normals policy, eta <= 0.005, no scene).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from conftest import shared_mesh_files
from meshtool.guard import flags_digest

THRESHOLD = 0.005
FILES = shared_mesh_files()


def _bake(path, out):
    """The flags the bake wrote, in the input's face order (as ``meshtool.load`` lists its
    faces): a PLY's ``normalize`` property; a split glTF's groups mapped back to the source
    faces through each mesh's ``extras.meshtool.primitives[].face_order``."""
    from meshtool.batch import bake_files
    from meshtool.render.flags import read_baked_flags
    (r,) = bake_files([path], out, jobs=1, threshold=THRESHOLD)
    if not r.ok:
        return None, r.error
    if r.output.lower().endswith(".ply"):
        flags = read_baked_flags(r.output)
        assert flags is not None and len(flags) == r.faces, r.output
    else:
        flags = _gltf_flags_in_load_order(r.output, path)
    return flags_digest(flags), None


def _gltf_flags_in_load_order(output, source):
    import base64

    import meshtool
    from meshtool.gltf import read_json
    table = {}
    for mi, m in enumerate(read_json(output).get("meshes", [])):
        for rec in ((m.get("extras") or {}).get("meshtool") or {}).get("primitives", []):
            if not rec.get("faces"):
                continue
            order = np.frombuffer(base64.b64decode(rec["face_order"]), "<u4")
            flags = np.zeros(rec["faces"], dtype=bool)
            flags[order[:rec["faces_normalize"]]] = True
            table[(mi, rec["source_primitive"])] = flags
    fs = meshtool.load(source).face_source
    out = np.ones(len(fs.face_mesh), dtype=bool)
    for (mi, pi), flags in table.items():
        sel = (np.asarray(fs.face_mesh) == mi) & (np.asarray(fs.face_primitive) == pi)
        out[sel] = flags[np.asarray(fs.face_local)[sel]]
    return out


def _info(path):
    from meshtool.info import info_files
    (rec,) = info_files([path], threshold=THRESHOLD, jobs=1)
    return (rec.summary["flags"]["sha256"], None) if rec.summary else (None, rec.error)


def _lod(path):
    from meshtool.lod import lod_statistics_files
    (rec,) = lod_statistics_files([path], jobs=1, ratios=(), refine=(), thresholds=(THRESHOLD,),
                                  criteria=("eta",))
    if rec.error:
        return None, rec.error
    (level,) = rec.levels
    assert level.kind == "original"
    return level.rate("eta", THRESHOLD).flags_sha256, None


def _report(path, out):
    from meshtool.report import write_report
    res = write_report([path], out, ratios=(), refine=(), thresholds=(THRESHOLD,),
                       criteria=("eta",), picture_size=(16, 16), jobs=1)
    if res.failures:
        return None, res.failures[0][1]
    (m,) = res.document["meshes"]
    return m["pictures"]["render"]["flags_sha256"], None


def _render(path, out):
    from meshtool.cli import main
    png = out / "r.png"
    out.mkdir(parents=True, exist_ok=True)
    rc = main(["render", str(path), "-o", str(png), "--flags", "compute", "--compare",
               "--size", "16x16", "--threshold", str(THRESHOLD)])
    if rc not in (0, 1) or not png.with_suffix(".json").is_file():
        return None, f"render exit {rc}"
    return json.loads(png.with_suffix(".json").read_text())["flags_sha256"], None


@pytest.mark.slow
@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_every_command_gives_the_same_flags(shared_meshes, path, tmp_path):
    got = {"info": _info(path), "bake": _bake(path, tmp_path / "bake"), "lod": _lod(path),
           "report": _report(path, tmp_path / "report"),
           "render --flags compute": _render(path, tmp_path / "render")}
    failed = {k: err for k, (digest, err) in got.items() if digest is None}
    if failed:     # a file no command can use: every command says so
        assert len(failed) == len(got), (failed, got)
        return
    digests = {k: digest for k, (digest, _) in got.items()}
    assert len(set(digests.values())) == 1, digests


def test_the_digest_tells_flags_apart():
    a = np.array([True, False, True])
    assert flags_digest(a) == flags_digest(a.copy())
    assert flags_digest(a) != flags_digest(~a)
    assert flags_digest(a) != flags_digest(np.append(a, False))    # the count is in it
    assert flags_digest(np.zeros(8, bool)) != flags_digest(np.zeros(9, bool))
