"""The lossless matrix: every file of ../shared/data/meshes (and the hand-made feature files)
baked to every output format, read back with independent readers (plyfile, pygltflib + numpy,
trimesh), every attribute the output can hold compared with the input's at every face
corner, and every attribute it cannot hold named under ``dropped``. Every glTF output goes
through the Khronos glTF-Validator (no error, no warning code the input lacks).

The expectations are docs/schema.md's mapping table, written out here (``PLY_NAMES`` and
``GLTF_SEMANTICS``), not taken from the writers.
"""

from __future__ import annotations

import base64
from pathlib import Path

import numpy as np
import plyfile
import pytest

from asset_fixtures import (gltf_accessor, gltf_triangles, meshlab_ply, obj_with_mtl,
                            quantized_gltf, read_gltf_file, binary_ply_with_lists)
from conftest import shared_mesh_files
from meshtool.asset import world_view
from meshtool.bake import BakeParameters, bake_file
from meshtool.io import read_asset
from test_gltf_write import _codes, validate

SHARED = [p for p in shared_mesh_files() if "MetalRoughSpheres" not in p.name]
#: (format, layout) of every output; glTF inputs to glTF are checked in test_gltf_write.py
OUTPUTS = [("ply", "split"), ("glb", "split"), ("gltf", "portable")]
_GLTF = (".gltf", ".glb")


def _fixtures(root: Path) -> list:
    """The hand-made feature files, written once."""
    root.mkdir(parents=True, exist_ok=True)
    meshlab_ply(root / "meshlab_ascii.ply")
    (root / "b").mkdir(exist_ok=True)
    meshlab_ply(root / "b" / "meshlab_binary.ply", binary=True)
    binary_ply_with_lists(root / "lists.ply")
    obj = obj_with_mtl(root / "obj")
    quantized_gltf(root / "quantized.glb")
    return [root / "meshlab_ascii.ply", root / "b" / "meshlab_binary.ply", root / "lists.ply",
            obj, root / "quantized.glb"]


@pytest.fixture(scope="module")
def matrix(tmp_path_factory):
    """{(input, format): (output path, FileBake)} for every input and output."""
    fixtures = _fixtures(tmp_path_factory.mktemp("fixtures"))
    out = tmp_path_factory.mktemp("lossless")
    got = {}
    for k, src in enumerate(SHARED + fixtures):
        for fmt, layout in OUTPUTS:
            if src.suffix.lower() in _GLTF and fmt != "ply":
                continue
            dst = out / f"{k}_{src.stem}_{layout}.{fmt}"
            got[(src, fmt)] = (dst, bake_file(src, dst, params=BakeParameters(), fmt=fmt,
                                              layout=layout))
    return got


def _cases():
    cases = [(p, f) for p in SHARED for f, _ in OUTPUTS
             if not (p.suffix.lower() in _GLTF and f != "ply")]
    names = ["meshlab_ascii.ply", "meshlab_binary.ply", "lists.ply", "model.obj",
             "quantized.glb"]
    cases += [(n, f) for n in names for f, _ in OUTPUTS if not (n.endswith(".glb") and f != "ply")]
    return cases


def _find(matrix, src, fmt):
    if isinstance(src, str):
        src = next(p for p, f in matrix if p.name == src and f == fmt)
    return src, matrix[(src, fmt)]


# ----------------------------------------------------------------------------- the table
def _uv_names(a, fmt):
    n = a.name.rsplit("_", 1)[-1] if fmt in ("gltf", "glb") else "0"
    suffix = "" if n in ("0", "") or not n.isdigit() else n
    return [f"s{suffix}", f"t{suffix}", f"w{suffix}"]


def ply_columns(asset):
    """{PLY property: (domain, expected values per canonical vertex / triangle, exact dtype or
    None)}: docs/schema.md's mapping of every input attribute to PLY."""
    fmt = asset.format
    gltf = fmt in ("gltf", "glb")
    cols = {}
    fp = asset.face_polygon if not asset.triangles_are_records() else None
    for a in asset.attributes:
        v = np.asarray(a.values)
        if a.domain == "corner":
            cols[a.name] = ("corner", v.reshape(len(v), -1), v.dtype)
            continue
        rows = (lambda x: x) if a.domain == "vertex" or fp is None else (lambda x: x[fp])
        if fmt == "ply":
            if a.counts is not None:
                cols[a.name] = (a.domain + "-ragged", (a.counts, v), v.dtype)
            elif a.is_list():
                cols[a.name] = (a.domain + "-list", rows(v), v.dtype)
            else:
                cols[a.name] = (a.domain, rows(v), v.dtype)
            continue
        if a.domain == "vertex":
            k = 1 if v.ndim == 1 else v.shape[1]
            if a.kind == "uv":
                names = _uv_names(a, fmt)[:k]
                v = v.astype(np.float64).copy()
                if gltf:
                    v[:, 1] = 1 - v[:, 1]
            elif a.kind == "color" and k in (3, 4):
                suffix = a.name.rsplit("_", 1)[-1] if gltf and a.name[-1].isdigit() and \
                    a.name.rsplit("_", 1)[-1] != "0" else ""
                names = [c + suffix for c in ("red", "green", "blue", "alpha")[:k]]
            elif a.kind == "tangent":
                names = ["tx", "ty", "tz", "tw"]
            else:
                names = [a.name] if k == 1 else [f"{a.name}_{i}" for i in range(k)]
            for i, nm in enumerate(names):
                col = v if v.ndim == 1 else v[:, i]
                cols[nm] = ("vertex", col, None if a.kind == "uv" and gltf else v.dtype)
            continue
        k = 1 if v.ndim == 1 else v.shape[1]
        if a.name == "facet_normal":
            names = ["facet_nx", "facet_ny", "facet_nz"]
        elif a.kind == "color" and k in (3, 4):
            names = ["red", "green", "blue", "alpha"][:k]
        else:
            names = [a.name] if k == 1 else [f"{a.name}_{i}" for i in range(k)]
        for i, nm in enumerate(names):
            col = rows(v if v.ndim == 1 else v[:, i])
            cols[nm] = ("face", col.astype(np.float32), np.dtype("float32"))
    return cols


def _ply_tables(ply):
    return {el.name: el for el in ply.elements}


def _list_rows(column):
    return [np.asarray(x) for x in column]


@pytest.mark.parametrize("src,fmt", [c for c in _cases() if c[1] == "ply"],
                         ids=lambda x: getattr(x, "name", x))
def test_ply_output_holds_every_input_attribute(src, fmt, matrix):
    src, (dst, fb) = _find(matrix, src, fmt)
    asset = read_asset(src)
    ply = plyfile.PlyData.read(str(dst))
    el = _ply_tables(ply)
    vert, face = el["vertex"].data, el["face"].data
    if asset.instances:
        wv = world_view(asset, morph=False)
        vrows, frows = wv.vertex_canonical, wv.face_canonical
        assert len(face) == wv.n_faces == fb.stats["world_faces"]
        assert fb.stats["faces"] == asset.n_faces
    else:
        vrows = frows = None
        assert len(face) == asset.n_faces and len(vert) == asset.n_vertices
        pos = np.c_[vert["x"], vert["y"], vert["z"]]
        assert vert["x"].dtype == asset.position_dtype
        np.testing.assert_array_equal(pos, asset.vertices.astype(asset.position_dtype))
        np.testing.assert_array_equal(np.stack(face["vertex_indices"]), asset.faces)
    names = set(vert.dtype.names) | set(face.dtype.names)
    missing = []
    for name, (domain, want, dtype) in ply_columns(asset).items():
        if name not in names:
            missing.append(name)
            continue
        if domain in ("vertex", "vertex-list"):
            got = vert[name] if domain == "vertex" else np.stack(vert[name])
            want = want if vrows is None else want[vrows]
        elif domain in ("face", "face-list"):
            got = face[name] if domain == "face" else np.stack(face[name])
            want = want if frows is None else want[frows]
        elif domain == "corner":
            got = np.stack(face[name])
        else:                                  # ragged face lists (PLY inputs)
            counts, flat = want
            starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
            rows = asset.face_polygon
            got = _list_rows(face[name])
            for t in range(len(got)):
                r = rows[t]
                np.testing.assert_array_equal(got[t], flat[starts[r]:starts[r] + counts[r]])
            continue
        if dtype is not None:
            assert got.dtype == np.dtype(dtype).newbyteorder("<"), name
            np.testing.assert_array_equal(got, want, err_msg=name)     # bit-exact
        else:                                   # glTF UVs: flipped, float32
            np.testing.assert_allclose(got, want, rtol=0, atol=2e-7, err_msg=name)
    for name in missing:                        # what PLY could not hold is named
        assert any(name in d for d in fb.dropped), (name, fb.dropped)
    flags = {"eta", "bound", "normalize", "quality"}
    assert flags <= set(face.dtype.names)
    assert set(np.unique(face["normalize"])) <= {0.0, 1.0}


def _corners_of_output(doc, buffers, mesh, semantic):
    """(file face index (n,), values (n, 3, k)) of ``semantic`` at the corners of every face
    of one output mesh of a built document (split: through ``file_faces`` and
    ``face_order``; portable: in order); None when a primitive lacks the attribute."""
    by_src: dict = {}
    for prim in mesh["primitives"]:
        by_src.setdefault(prim["extras"]["meshtool"]["source_primitive"], []).append(prim)
    idx, vals = [], []
    for rec in mesh["extras"]["meshtool"]["primitives"]:
        file_faces = np.frombuffer(base64.b64decode(rec["file_faces"]), "<u4").astype(np.int64)
        order = np.frombuffer(base64.b64decode(rec["face_order"]), "<u4").astype(np.int64) \
            if "face_order" in rec else np.arange(rec["faces"])
        k = 0
        for prim in by_src[rec["source_primitive"]]:
            if semantic not in prim["attributes"]:
                return None
            t = gltf_triangles(doc, buffers, prim)
            v = gltf_accessor(doc, buffers, prim["attributes"][semantic])
            idx.append(file_faces[order[k:k + len(t)]])
            vals.append(v[t])
            k += len(t)
    return np.concatenate(idx), np.concatenate(vals)


def _all_corners(doc, buffers, semantic):
    parts = [_corners_of_output(doc, buffers, m, semantic) for m in doc["meshes"]]
    if any(p is None for p in parts):
        return None
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def gltf_expectations(asset):
    """({glTF semantic: (expected (F, 3, k) per corner, atol)}, the (domain, name) of the
    input attributes they cover) for a non-glTF input: docs/schema.md's mapping to glTF.
    UV sets first (V flipped), then colours, vertex before face (integer colours normalized,
    OFF's 0..255 floats scaled)."""
    out, covered = {}, set()
    fp = asset.face_polygon if not asset.triangles_are_records() else None
    faces = asset.faces
    n_uv = n_col = 0

    def per_corner(a_values, domain):
        v = np.asarray(a_values)
        if domain == "vertex":
            return v[faces]
        rows = v if fp is None else v[fp]
        return np.repeat(rows.reshape(len(rows), 1, -1), 3, axis=1)

    by = {d: {a.name: a for a in asset.attributes if a.domain == d and not a.is_list()}
          for d in ("vertex", "face")}
    uvs = []
    for a in asset.attributes:
        if a.domain == "vertex" and a.kind == "uv" and a.values.ndim == 2:
            uvs.append((a.values[faces], [("vertex", a.name)]))
    for su, sv in (("s", "t"), ("u", "v"), ("texture_u", "texture_v")):
        if su in by["vertex"] and sv in by["vertex"]:
            uvs.append((np.c_[by["vertex"][su].values, by["vertex"][sv].values][faces],
                        [("vertex", su), ("vertex", sv)]))
    for a in asset.attributes:
        if a.domain == "corner" and a.kind == "uv":
            uvs.append((a.values, [("corner", a.name)]))
    for uv, keys in uvs:
        uv = np.asarray(uv, dtype=np.float64)[..., :2].copy()
        uv[..., 1] = 1 - uv[..., 1]
        out[f"TEXCOORD_{n_uv}"] = (np.where(np.isfinite(uv), uv, 0.0), 2e-7)
        covered.update(keys)
        n_uv += 1
    for domain in ("vertex", "face"):
        g = by[domain]
        if all(c in g for c in ("red", "green", "blue")):
            cols = [g[c] for c in ("red", "green", "blue", "alpha") if c in g]
            c = np.c_[tuple(x.values for x in cols)].astype(np.float64)
            if {x.values.dtype for x in cols} in ({np.dtype("uint8")}, {np.dtype("uint16")}):
                c = c / np.iinfo(cols[0].values.dtype).max
            else:
                c = np.clip(c, 0, 1)
            out[f"COLOR_{n_col}"] = (per_corner(c, domain), 1e-7)
            covered.update((domain, x.name) for x in cols)
            n_col += 1
        for a in asset.attributes:
            if a.domain == domain and a.kind == "color" and a.values.ndim == 2 and \
                    a.values.shape[1] in (3, 4) and (domain, a.name) not in covered:
                c = a.values.astype(np.float64)
                if c.size and np.nanmax(c) > 1:
                    c = c / 255.0
                out[f"COLOR_{n_col}"] = (per_corner(np.clip(c, 0, 1), domain), 1e-6)
                covered.add((domain, a.name))
                n_col += 1
    return out, covered


@pytest.mark.parametrize("src,fmt", [c for c in _cases() if c[1] != "ply"],
                         ids=lambda x: getattr(x, "name", x))
def test_gltf_output_holds_every_input_attribute(src, fmt, matrix):
    src, (dst, fb) = _find(matrix, src, fmt)
    asset = read_asset(src)
    doc, buffers = read_gltf_file(dst)
    faces, pos = _all_corners(doc, buffers, "POSITION")
    assert sorted(faces.tolist()) == list(range(asset.n_faces))     # every file face, once
    want_pos = asset.vertices[asset.faces].astype(np.float32)
    np.testing.assert_array_equal(pos.astype(np.float32), want_pos[faces])
    expect, covered = gltf_expectations(asset)
    for semantic, (want, atol) in expect.items():
        got = _all_corners(doc, buffers, semantic)
        assert got is not None, (semantic, "missing")
        np.testing.assert_allclose(got[1], want[got[0]], rtol=0, atol=atol, err_msg=semantic)
    # everything else of the input: a custom attribute, a structure, or named as dropped
    semantics = {s for m in doc["meshes"] for p in m["primitives"] for s in p["attributes"]}
    for a in asset.attributes:
        if (a.domain, a.name) in covered:
            continue
        if a.domain == "face" and a.name in ("material", "group", "texnumber"):
            continue
        custom = "_" + "".join(c if c.isalnum() else "_" for c in a.name).upper()
        if not (custom in semantics or f"{custom}_{a.domain.upper()}" in semantics):
            assert any(a.name in d for d in fb.dropped), (a.name, fb.dropped)


@pytest.fixture(scope="module")
def reports(matrix):
    paths = [dst for (src, fmt), (dst, _) in matrix.items() if fmt != "ply"]
    return validate(paths)


@pytest.mark.parametrize("src,fmt", [c for c in _cases() if c[1] != "ply"],
                         ids=lambda x: getattr(x, "name", x))
def test_validator_on_every_gltf_output(src, fmt, matrix, reports):
    src, (dst, fb) = _find(matrix, src, fmt)
    rep = reports[str(dst)]
    assert rep["fatal"] is None and rep["numErrors"] == 0, rep["messages"][:5]
    assert rep["numWarnings"] == 0, rep["messages"][:5]
    assert not _codes(rep)


def test_ply_inputs_read_as_plyfile_reads_them(shared_meshes):
    """The expectation side of the matrix for PLY inputs: the asset's properties are
    plyfile's, name by name, bit-exact (files plyfile can parse)."""
    for path in sorted(shared_meshes.rglob("*.ply")):
        try:
            ref = plyfile.PlyData.read(str(path))
        except Exception:          # plyfile rejects ply/assimp/Wuson.ply's header (MANIFEST)
            continue
        asset = read_asset(path)
        v = ref["vertex"].data
        for a in asset.by_domain("vertex"):
            np.testing.assert_array_equal(a.values, v[a.name], err_msg=f"{path} {a.name}")
        f = ref["face"].data
        for a in asset.by_domain("face"):
            if a.counts is None and not a.is_list():
                np.testing.assert_array_equal(a.values, f[a.name], err_msg=f"{path} {a.name}")
        assert asset.comments == tuple(("comment", c) for c in ref.comments) + \
            tuple(("obj_info", c) for c in ref.obj_info) or \
            {c for _, c in asset.comments} == set(ref.comments) | set(ref.obj_info)


def test_trimesh_reads_the_uvs_of_a_glb_output(matrix):
    """A third reader on one textured output: trimesh's GLB loader gives the OBJ's UVs back
    (V flipped twice: trimesh flips glTF's V on load)."""
    trimesh = pytest.importorskip("trimesh")
    src, (dst, _) = _find(matrix, "model.obj", "glb")
    scene = trimesh.load(str(dst), process=False, force="scene")
    asset = read_asset(src)
    uv = asset.attribute("texcoord").values
    for geom in scene.geometry.values():
        got = np.asarray(geom.visual.uv)
        for p, t in zip(np.asarray(geom.vertices), got):
            k = np.flatnonzero((np.abs(asset.vertices - p) < 1e-6).all(axis=1))
            assert any(np.allclose(uv[i], t, atol=1e-6) for i in k)
