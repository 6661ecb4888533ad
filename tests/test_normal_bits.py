"""--normal-bits: flags decided for the normals as they will be after N-bit snorm quantization.

The kernel is checked against meshoptimizer's formula by hand and against gltfpack's real
output; the guard's decision against the numpy reference bound of the quantized normals; the
end-to-end claim (verify passes after gltfpack) on real shared glTF samples.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import meshtool
from meshtool.criteria import face_criteria
from meshtool.errors import BadParameterError
from meshtool.guard import check_normal_bits, decide_normalize
from meshtool.kernels.criteria import face_bound
from meshtool.kernels.quantize import quantization_margin, quantized_normals, \
    snorm_dequantize, snorm_quantize
from meshtool.verify import verify

REPO = Path(__file__).resolve().parent.parent
GLTFPACK = REPO / "tests" / "js" / "node_modules" / ".bin" / "gltfpack"
DEFAULT_PLY = REPO / "data" / "default.ply"
ASSETS = ["SheenChair-glTF/SheenChair.gltf", "NormalTangentTest-glTF-Binary/NormalTangentTest.glb",
          "Suzanne-glTF/Suzanne.gltf"]


def test_snorm_quantize_is_meshopts_formula():
    # int(v * 127 + 0.5) toward zero; negative: int(v * 127 - 0.5); clamped to [-1, 1]
    v = np.array([0.0, 1.0, -1.0, 2.0, -3.0, 0.5 / 127, -0.5 / 127, 0.3, -0.3, 0.999])
    assert snorm_quantize(v, 8).tolist() == [0, 127, -127, 127, -127, 1, -1, 38, -38, 127]
    assert snorm_quantize([1.0, -1.0], 16).tolist() == [32767, -32767]
    assert snorm_quantize([1.0], 12).tolist() == [2047]
    assert snorm_dequantize([127, -127, -128], 8).tolist() == [1.0, -1.0, -1.0]
    assert quantized_normals([[0.0, 0.6, 0.8]], 8).dtype == np.float32


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.sampled_from([8, 10, 12, 16]))
def test_quantized_bound_within_the_proved_margin(seed, bits):
    """docs/numerics.md: bound(q) <= bound(n) + sqrt(3)/2 * step, for any rounding within
    half a step (meshopt's, and a random one)."""
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    n = axis + rng.normal(scale=rng.uniform(0, 0.3), size=(64, 3, 3))
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    n32 = n.astype(np.float32)
    base = face_bound(n32.astype(np.float64))
    step = 1.0 / (2 ** (bits - 1) - 1)
    q = quantized_normals(n32, bits).astype(np.float64)
    # meshopt rounds in float32 (the product v*s and the +0.5, each within u*2^(bits-1) of a
    # step) and the decoded value is float32 (u): up to 0.501 steps at 16 bits (seed 120)
    eps = float(np.finfo(np.float32).eps)
    extra = 2 * eps * 2 ** (bits - 1) * step + eps
    assert np.all(np.abs(q - n32) <= step / 2 + extra)
    rnd = n32 + rng.uniform(-step / 2, step / 2, size=n32.shape)
    for qq, slack in ((q, np.sqrt(3) * extra), (rnd, 0.0)):
        assert np.all(face_bound(qq) <= base + quantization_margin(bits) * (1 + 1e-6) + slack
                      + 1e-12)


@pytest.mark.parametrize("bits", [8, 16])
def test_guard_skips_only_where_the_quantized_bound_holds(bits):
    # faces whose bound lies just under the threshold (two normals phi apart, 1 - cos(phi/2)
    # in [0.005 - 2 margins, 0.005]), turned at random: quantization decides many of them
    rng = np.random.default_rng(bits)
    b = rng.uniform(max(0.0, 0.005 - 2 * quantization_margin(bits)), 0.005, size=4000)
    phi = 2 * np.arccos(1 - b)
    local = np.zeros((4000, 3, 3))
    local[:, [0, 2], 2] = 1
    local[:, 1, 0], local[:, 1, 2] = np.sin(phi), np.cos(phi)
    rot, _ = np.linalg.qr(rng.normal(size=(4000, 3, 3)))
    n = np.einsum("fij,fcj->fci", rot, local).astype(np.float32)
    crit = face_criteria(n.astype(np.float64))
    plain = decide_normalize(crit, criterion="bound", corner_normals=n).normalize
    d = decide_normalize(crit, criterion="bound", corner_normals=n, normal_bits=bits).normalize
    ref = face_bound(quantized_normals(n, bits).astype(np.float64))   # numpy reference
    assert not np.any(plain & ~d)                       # it only ever adds normalize
    assert np.array_equal(d, plain | ~(ref <= 0.005))   # exactly where the quantized bound fails
    assert 0 < np.count_nonzero(d & ~plain) < len(n)


def test_normal_bits_errors_and_the_record(tmp_path):
    for bad in (7, 9, True, "8", 8.0, -8):
        with pytest.raises(BadParameterError, match="normal_bits must be one of 8, 10, 12, 16"):
            check_normal_bits(bad)
    with pytest.raises(BadParameterError, match="normal_bits"):
        meshtool.bake(meshtool.load(DEFAULT_PLY), normal_bits=9)
    from meshtool.cli import main
    assert main(["bake", str(DEFAULT_PLY), "-o", str(tmp_path / "x"), "--normal-bits", "9"]) == 2
    r = meshtool.bake_files([DEFAULT_PLY], tmp_path / "o", normal_bits=8, jobs=1)[0]
    r0 = meshtool.bake_files([DEFAULT_PLY], tmp_path / "p", jobs=1)[0]
    from meshtool.io.ply_write import read_ply_record
    assert read_ply_record(r.output)["parameters"]["normal_bits"] == 8
    assert "normal_bits" not in read_ply_record(r0.output)["parameters"]   # old records equal
    assert r.faces_normalize >= r0.faces_normalize
    assert meshtool.bake_files([DEFAULT_PLY], tmp_path / "o", normal_bits=8,
                               jobs=1)[0].status == "up to date"
    assert meshtool.bake_files([DEFAULT_PLY], tmp_path / "o", jobs=1)[0].status == "baked"


def _gltfpack(src, dst, *opts):
    if not GLTFPACK.is_file():
        pytest.skip("gltfpack not installed (cd tests/js && npm install)")
    cp = subprocess.run([str(GLTFPACK), "-i", str(src), "-o", str(dst), *opts],
                        capture_output=True, text=True)
    assert cp.returncode == 0, cp.stderr


def _raw_normals(path):
    """Every NORMAL accessor of a GLB as stored integers (gltfpack's output)."""
    import pygltflib
    from meshtool.verify.gltf import _Doc, accessor
    doc = _Doc(Path(path))
    g = doc.g
    out = []
    for mesh in g.meshes:
        for prim in mesh.primitives:
            assert g.accessors[prim.attributes.NORMAL].normalized
            out.append(accessor(doc, prim.attributes.NORMAL, raw=True).astype(np.int64))
    assert pygltflib
    return np.concatenate(out)


@pytest.mark.parametrize("bits, opts", [(8, ("-ke",)), (16, ("-ke", "-vn", "16"))])
def test_kernel_equals_gltfpack_bit_for_bit(tmp_path, shared_meshes, bits, opts):
    res = meshtool.bake_files([shared_meshes / "gltf" / ASSETS[1]], tmp_path, jobs=1,
                              summary=False)[0]
    _gltfpack(res.output, tmp_path / "p.glb", *opts)
    import pygltflib
    g = pygltflib.GLTF2().load(res.output)
    from meshtool.verify.gltf import _Doc, accessor
    doc = _Doc(Path(res.output))
    ours = np.concatenate([snorm_quantize(accessor(doc, p.attributes.NORMAL), bits)
                           for m in g.meshes for p in m.primitives])
    theirs = _raw_normals(tmp_path / "p.glb")
    assert set(map(tuple, theirs.tolist())) == set(map(tuple, ours.tolist()))


def test_sheenchair_figures_of_the_issue(tmp_path, shared_meshes):
    """gltfpack -ke (8 bits) makes 71 of SheenChair's 6,825 skip faces unsafe; -vn 16 none;
    no flags survive its defaults; --normal-bits 8 then -ke: none."""
    src = shared_meshes / "gltf" / ASSETS[0]
    res = meshtool.bake_files([src], tmp_path / "b", jobs=1, summary=False)[0]
    for name, opts in (("ke", ("-ke",)), ("ke16", ("-ke", "-vn", "16")), ("def", ())):
        _gltfpack(res.output, tmp_path / f"{name}.glb", *opts)
    r = verify(tmp_path / "ke.glb")
    assert (r.faces_skip, r.unsafe, r.missing) == (6825, 71, 0)
    assert r.geometry_changed is True and r.threshold_source == "record"
    _check_unsafe_by_sampling(tmp_path / "ke.glb", r)
    assert verify(tmp_path / "ke16.glb").unsafe == 0
    with pytest.raises(meshtool.BadFileError, match="no normalize flags"):
        verify(tmp_path / "def.glb")
    res8 = meshtool.bake_files([src], tmp_path / "b8", normal_bits=8, jobs=1, summary=False)[0]
    _gltfpack(res8.output, tmp_path / "ke8.glb", "-ke")
    r8 = verify(tmp_path / "ke8.glb")
    assert r8.safe and r8.faces_skip == res8.faces - res8.faces_normalize > 0


def _check_unsafe_by_sampling(path, rec):
    """Brute force: the largest |1 - |N'|| over dense barycentric samples of each skip face is
    at most its bound, and faces whose samples exceed the threshold are counted unsafe."""
    from meshtool.verify.gltf import read_gltf_parts
    parts, _ = read_gltf_parts(path)
    k = 24
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1))
    keep = i + j <= k
    lam = np.stack([i[keep], j[keep], k - i[keep] - j[keep]], axis=1) / k    # (S, 3)
    over = 0
    for p in parts:
        sel = p.tri_vertices[p.flags == 0]
        cn = p.normals[sel].astype(np.float64)                               # (F, 3, 3)
        pts = np.einsum("sc,fcx->fsx", lam, cn)
        sampled = np.abs(1 - np.linalg.norm(pts, axis=2)).max(axis=1)
        assert np.all(sampled <= face_bound(cn) + 1e-12)
        over += int(np.count_nonzero(sampled > rec.threshold))
    assert 0 < over <= rec.unsafe


@pytest.mark.parametrize("asset", ASSETS[1:])
def test_verify_passes_after_gltfpack_for_the_bits_baked(tmp_path, shared_meshes, asset):
    src = shared_meshes / "gltf" / asset
    for bits, opts in ((8, ("-ke",)), (16, ("-ke", "-vn", "16"))):
        res = meshtool.bake_files([src], tmp_path / str(bits), normal_bits=bits, jobs=1,
                                  summary=False)[0]
        _gltfpack(res.output, tmp_path / f"{bits}.glb", *opts)
        r = verify(tmp_path / f"{bits}.glb")
        assert r.safe and r.faces_skip == res.faces - res.faces_normalize, (bits, r)
        assert json.loads(json.dumps(r.to_json()))["safe"]


def test_gltfpack_vn_12_normals_are_a_sixteenth_long(tmp_path, shared_meshes):
    """gltfpack -vn 12 stores 12-bit values in 16-bit normalized containers: readers decode
    normals of length 2047/32767, and no skip flag can hold (docs/verify.md)."""
    res = meshtool.bake_files([shared_meshes / "gltf" / ASSETS[1]], tmp_path, normal_bits=12,
                              jobs=1, summary=False)[0]
    _gltfpack(res.output, tmp_path / "p.glb", "-ke", "-vn", "12")
    r = verify(tmp_path / "p.glb")
    assert r.unsafe == r.faces_skip > 0
    assert r.worst_bound == pytest.approx(1 - 2047 / 32767, abs=2e-3)


@pytest.mark.parametrize("which", ["ply", "gltf"])
def test_bake_decides_for_the_quantized_stored_normals(shared_meshes, which):
    """bake(normal_bits=8) (decide_flags, the one decision): every skip face's exact bound of
    its 8-bit quantized stored normals is within the threshold, the flags only add normalize
    faces to the float32 bake's, and quantization decides some faces."""
    from meshtool.guard import quantized_bound
    src = DEFAULT_PLY if which == "ply" else shared_meshes / "gltf" / ASSETS[2]
    mesh = meshtool.load(src)
    r0, r8 = meshtool.bake(mesh), meshtool.bake(mesh, normal_bits=8)
    assert r8.params.normal_bits == 8 and r0.params.normal_bits is None
    if r8.vertex_normals is not None:
        bq = quantized_bound(8, mesh.faces, r8.vertex_normals)
    else:
        bq = quantized_bound(8, corner_normals32=r8.corner_normals)
    skip = ~r8.normalize
    assert skip.any() and np.all(bq[skip] <= r8.params.threshold)
    assert np.all(r8.normalize >= r0.normalize)
    assert np.count_nonzero(r8.normalize) > np.count_nonzero(r0.normalize)


def test_bake_with_a_scene_keeps_the_quantized_mesh_space_decision(shared_meshes):
    """A glTF asset under a scene is decided per instance in world space; with normal_bits
    the mesh-space decision of the quantized normals stays in (gltfpack quantizes the
    mesh-space normals): no skip face's quantized bound exceeds the threshold."""
    from meshtool.guard import quantized_bound
    from meshtool.scene import Camera, DirectionalLight, Material, Scene
    scene = Scene(lights=(DirectionalLight(direction=[0.0, 0.0, -1.0]),),
                  cameras=(Camera(position=[0, 0, 5.0], target=[0, 0, 0.0]),),
                  default_material=Material(ks=0.0, shininess=64.0), diffuse_budget=0.005)
    mesh = meshtool.load(shared_meshes / "gltf" / ASSETS[2])
    assert mesh.asset is not None and mesh.asset.instances
    r8 = meshtool.bake(mesh, scene=scene, normal_bits=8)
    bq = quantized_bound(8, mesh.faces, r8.vertex_normals) if r8.vertex_normals is not None \
        else quantized_bound(8, corner_normals32=r8.corner_normals)
    skip = ~r8.normalize
    assert skip.any() and np.all(bq[skip] <= r8.params.threshold)
