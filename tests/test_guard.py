"""The specular guard: exact flags on tiny hand-built meshes, what each scene evaluates.

The face used throughout is geometrically flat (the unit right triangle in z = 0) with corner
normals tilted 0.04 rad from +z toward azimuths 0, 120 and 240 degrees::

        (0,1,0)
          | \\
          |   \\          normals: (sin a cos t, sin a sin t, cos a), a = 0.04 rad
          |     \\        eta ~ 0.0018 < 0.005 (the diffuse criterion passes)
        (0,0,0)---(1,0,0)  bound = 1 - cos a = 0.0008; with n = 64: 1 - (1 - b)^64 = 0.0499

so it skips normalization for diffuse shading, and must be vetoed wherever a highlight with
n = 64 can fall on it.
"""

from __future__ import annotations

import numpy as np
import pytest

from meshtool.criteria import face_criteria
from meshtool.guard import decide_normalize
from meshtool.kernels.criteria import face_specular
from meshtool.mesh import FaceSource, Mesh
from meshtool.scene import Camera, DirectionalLight, Material, PointLight, Scene

A = 0.04
TILTED = np.array([[np.sin(A) * np.cos(t), np.sin(A) * np.sin(t), np.cos(A)]
                   for t in np.deg2rad([0, 120, 240])])
TRI = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])


def _mesh(corner_normals, vertices=TRI, faces=None, **kw):
    cn = np.asarray(corner_normals, dtype=np.float64).reshape(-1, 3, 3)
    if faces is None:
        faces = np.tile([0, 1, 2], (len(cn), 1))
    return Mesh(vertices=vertices, faces=faces, corner_normals=cn, **kw)


def _decide(mesh, scene, **kw):
    crit = face_criteria(mesh.corner_normals)
    return decide_normalize(crit, scene=scene, mesh=mesh, **kw)


SHINY = Material(kd=0.5, ks=0.5, shininess=64, name="shiny")
DIFFUSE = Material(kd=0.8, ks=0.0, shininess=64, name="matte")
OVERHEAD_ORTHO = Camera(position=[0.3, 0.3, 5], target=[0.3, 0.3, 0], projection="orthographic")
OVERHEAD_PERSP = Camera(position=[0.3, 0.3, 3], target=[0.3, 0.3, 0])
SUN_OVERHEAD = DirectionalLight(direction=[0, 0, -1])


def test_the_face_itself():
    crit = face_criteria(TILTED[None])
    assert 0.0015 < crit.eta[0] < 0.002
    assert crit.bound[0] == pytest.approx(1 - np.cos(A), rel=1e-9)
    assert face_specular(crit.bound, 64)[0] == pytest.approx(1 - np.cos(A) ** 64, rel=1e-9)
    assert face_specular(crit.bound, 64)[0] > 0.04


def test_flat_low_eta_face_under_a_highlight_is_vetoed():
    scene = Scene(lights=(SUN_OVERHEAD,), cameras=(OVERHEAD_ORTHO,), default_material=SHINY)
    d = _decide(_mesh(TILTED), scene)
    assert d.normalize.tolist() == [True]
    assert d.highlight.tolist() == [True]
    assert d.effects["rule"] == "highlight_test"
    # the same with a perspective camera and a point light right above
    scene = Scene(lights=(PointLight(position=[0.3, 0.3, 4]),), cameras=(OVERHEAD_PERSP,),
                  default_material=SHINY)
    d = _decide(_mesh(TILTED), scene)
    assert d.normalize.tolist() == [True] and d.highlight.tolist() == [True]


def test_same_face_with_ks_zero_is_not_vetoed():
    scene = Scene(lights=(SUN_OVERHEAD,), cameras=(OVERHEAD_ORTHO,), default_material=DIFFUSE)
    d = _decide(_mesh(TILTED), scene)
    assert d.normalize.tolist() == [False]
    assert d.highlight is None


def test_face_that_faces_away_from_every_light_is_not_vetoed():
    # lights below the horizon of the face, viewer above: H.n <= 0.38, 0.5 * 0.38^64 ~ 1e-27
    scene = Scene(lights=(DirectionalLight(direction=[-1, 0, 1]), DirectionalLight(direction=[0, -1, 1])),
                  cameras=(OVERHEAD_ORTHO,), default_material=SHINY)
    d = _decide(_mesh(TILTED), scene)
    assert d.normalize.tolist() == [False]
    assert d.highlight.tolist() == [False]
    # a point light below and to the side, perspective camera above
    scene = Scene(lights=(PointLight(position=[5, 0.3, -1]),), cameras=(OVERHEAD_PERSP,),
                  default_material=SHINY)
    d = _decide(_mesh(TILTED), scene)
    assert d.normalize.tolist() == [False] and d.highlight.tolist() == [False]


@pytest.mark.parametrize("shininess", [0.0, 64.0])
def test_no_highlight_where_h_dot_n_is_negative_even_with_exponent_zero(shininess):
    """max(N.H, 0)^n is 0 for N.H <= 0 (the renderer adds nothing there), also for n = 0
    (glTF roughness 1 derives n = 0), not 0^0 = 1."""
    below = Camera(position=[0.3, 0.3, -5], target=[0.3, 0.3, 0], projection="orthographic")
    below_persp = Camera(position=[0.3, 0.3, -3], target=[0.3, 0.3, 0])
    for light, cam in ((DirectionalLight(direction=[0, 0, 1]), below),
                       (PointLight(position=[0.3, 0.3, -4]), below_persp)):
        scene = Scene(lights=(light,), cameras=(cam,),
                      default_material=Material(ks=0.5, shininess=shininess))
        d = _decide(_mesh(TILTED), scene)
        assert d.highlight.tolist() == [False] and d.normalize.tolist() == [False]


def test_highlight_with_small_enough_specular_error_may_skip():
    # n = 1: specular error 1 - (1 - b) = b = 0.0008 <= 0.005
    scene = Scene(lights=(SUN_OVERHEAD,), cameras=(OVERHEAD_ORTHO,),
                  default_material=Material(ks=0.5, shininess=1))
    d = _decide(_mesh(TILTED), scene)
    assert d.normalize.tolist() == [False] and d.highlight.tolist() == [True]
    # a larger specular budget lets the n = 64 face skip too
    scene = Scene(lights=(SUN_OVERHEAD,), cameras=(OVERHEAD_ORTHO,), default_material=SHINY,
                  specular_budget=0.05)
    d = _decide(_mesh(TILTED), scene)
    assert d.normalize.tolist() == [False] and d.highlight.tolist() == [True]


def test_absolute_level_decides_whether_a_highlight_matters():
    # H = +z is inside the cone: the term is ks * intensity; just below / at the level
    level = 0.5 / 255
    for ks, expected in ((level * 0.999, False), (level, True)):
        scene = Scene(lights=(SUN_OVERHEAD,), cameras=(OVERHEAD_ORTHO,),
                      default_material=Material(ks=ks, shininess=64))
        d = _decide(_mesh(TILTED), scene)
        assert d.highlight.tolist() == [expected]
        assert d.normalize.tolist() == [expected]
    # two lights each below the level add up above it
    half = Scene(lights=(SUN_OVERHEAD, SUN_OVERHEAD), cameras=(OVERHEAD_ORTHO,),
                 default_material=Material(ks=level * 0.6, shininess=64))
    assert _decide(_mesh(TILTED), half).highlight.tolist() == [True]


def test_view_independent_rules():
    for scene in (Scene(lights=(SUN_OVERHEAD,), any_view=True, default_material=SHINY),
                  Scene(lights=(SUN_OVERHEAD,), cameras=(OVERHEAD_ORTHO,), any_view=True,
                        default_material=SHINY),
                  Scene(default_material=SHINY)):                       # no light, no camera
        d = _decide(_mesh(TILTED), scene)
        assert d.normalize.tolist() == [True] and d.highlight.tolist() == [True]
        assert d.effects["rule"] == "view_independent"
        assert "specular_view_independent" in d.effects
        assert not any(k.startswith("highlight_") for k in d.effects)
    d = _decide(_mesh(TILTED), Scene(any_view=True, default_material=Material(ks=0.5, shininess=1)))
    assert d.normalize.tolist() == [False]


def test_no_scene_is_diffuse_only_for_files_without_materials():
    mesh = _mesh(TILTED)
    crit = face_criteria(mesh.corner_normals)
    for d in (decide_normalize(crit), decide_normalize(crit, mesh=mesh)):
        assert d.normalize.tolist() == [False] and d.highlight is None
        assert d.effects["rule"] == "none"


def test_no_scene_gltf_materials_are_derived():
    # Steel: metallic, roughness 0.5 -> n = 30, specular error 1 - cos(a)^30 = 0.024 -> vetoed;
    # Chalk: roughness 1 -> n = 0 -> specular error 0 -> skips
    fs = FaceSource(face_node=np.zeros(2), face_mesh=np.zeros(2), face_primitive=np.zeros(2),
                    face_local=np.arange(2), face_material=[0, 1],
                    materials=({"name": "Steel", "metallic": 1.0, "roughness": 0.5,
                                "base_color": (0.8, 0.8, 0.8, 1.0)},
                               {"name": "Chalk", "metallic": 0.0, "roughness": 1.0,
                                "base_color": (1, 1, 1, 1)}),
                    mesh_names=("m",))
    mesh = _mesh([TILTED, TILTED], face_source=fs)
    d = decide_normalize(face_criteria(mesh.corner_normals), mesh=mesh)
    assert d.normalize.tolist() == [True, False]
    assert d.highlight.tolist() == [True, True]
    assert d.effects["rule"] == "view_independent"


def test_per_face_materials_and_undefined_faces():
    fs = FaceSource(face_node=np.zeros(4), face_mesh=np.zeros(4), face_primitive=np.zeros(4),
                    face_local=np.arange(4), face_material=[0, 1, 0, 0],
                    materials=({"name": "shiny"}, {"name": "matte"}), mesh_names=("m",))
    nan = TILTED.copy()
    nan[1] = np.nan
    verts = np.vstack([TRI, [[2, 0, 0], [2, 0, 0], [3, 0, 0]]])
    faces = np.array([[0, 1, 2], [0, 1, 2], [0, 1, 2], [3, 4, 5]])          # face 3 degenerate
    mesh = _mesh([TILTED, TILTED, nan, TILTED], vertices=verts, faces=faces, face_source=fs)
    scene = Scene(lights=(SUN_OVERHEAD,), cameras=(OVERHEAD_ORTHO,),
                  materials={"shiny": SHINY, "matte": DIFFUSE}, gltf_materials="default")
    d = _decide(mesh, scene)
    assert d.normalize.tolist() == [True, False, True, True]
    assert d.highlight.tolist() == [True, False, True, True]
    assert d.effects["n_specular_faces"] == 3
    assert d.normalize.dtype == bool and d.highlight.dtype == bool


def test_threshold_defaults_to_the_scene_diffuse_budget():
    b = np.deg2rad(4.7)                                  # eta ~ 0.0076
    cn = np.array([[np.sin(b) * np.cos(t), np.sin(b) * np.sin(t), np.cos(b)]
                   for t in np.deg2rad([0, 120, 240])])
    mesh = _mesh(cn)
    eta = face_criteria(mesh.corner_normals).eta[0]
    assert 0.005 < eta < 0.01
    assert _decide(mesh, Scene(diffuse_budget=0.01)).normalize.tolist() == [False]
    assert _decide(mesh, Scene(diffuse_budget=0.01), threshold=0.005).normalize.tolist() == [True]
    assert _decide(mesh, Scene()).normalize.tolist() == [True]


def test_scene_without_specular_material_runs_no_specular_code():
    scene = Scene(lights=(SUN_OVERHEAD, PointLight(position=[0, 0, 3])),
                  cameras=(OVERHEAD_ORTHO, OVERHEAD_PERSP), default_material=DIFFUSE)
    d = _decide(_mesh([TILTED] * 5), scene)
    assert d.highlight is None
    assert d.effects["rule"] == "none" and d.effects["n_specular_faces"] == 0
    spec_keys = {"specular_error", "specular_view_independent", "highlight_prepare",
                 "highlight_constant_h",
                 "highlight_varying_h", "n_constant_h", "n_varying_h"}
    assert not spec_keys & set(d.effects)
    assert set(d.effects) == {"diffuse", "materials", "n_specular_faces", "rule"}


def test_effects_record_what_the_scene_calls_for():
    mesh = _mesh([TILTED] * 3)
    # directional lights and orthographic cameras only: one H per light and camera
    scene = Scene(lights=(SUN_OVERHEAD, DirectionalLight(direction=[1, 0, -1])),
                  cameras=(OVERHEAD_ORTHO,), default_material=SHINY)
    e = _decide(mesh, scene).effects
    assert e["n_constant_h"] == 2 and e["n_varying_h"] == 0
    assert "highlight_constant_h" in e and "highlight_varying_h" not in e
    assert e["n_lights"] == 2 and e["n_cameras"] == 1
    # a point light and a perspective camera: H varies over every face
    scene = Scene(lights=(SUN_OVERHEAD, PointLight(position=[0, 0, 3])),
                  cameras=(OVERHEAD_ORTHO, OVERHEAD_PERSP), default_material=SHINY)
    e = _decide(mesh, scene).effects
    assert e["n_constant_h"] == 1 and e["n_varying_h"] == 3
    assert isinstance(e["highlight_varying_h"], float) and e["highlight_varying_h"] >= 0
    assert e["n_highlight_faces"] == 3


def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def test_faces_without_highlight_really_have_none():
    """End to end: where the guard says no highlight, the sampled specular term stays below the level."""
    rng = np.random.default_rng(21)
    f = 400
    c = rng.uniform(-1, 1, size=(f, 3))
    tri = c[:, None, :] + 0.05 * rng.normal(size=(f, 3, 3))
    fn = _unit(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    cn = _unit(fn[:, None, :] + 0.05 * rng.normal(size=(f, 3, 3)))
    mesh = Mesh(vertices=tri.reshape(-1, 3), faces=np.arange(3 * f).reshape(f, 3), corner_normals=cn)
    lights = (PointLight(position=[0.5, 2.0, 1.0], intensity=0.7), DirectionalLight(direction=[0, -1, -1]))
    cams = (Camera(position=[0, 0, 3], target=[0, 0, 0]),
            Camera(position=[3, 0, 0], target=[0, 0, 0], projection="orthographic"))
    mat = Material(ks=0.6, shininess=40)
    scene = Scene(lights=lights, cameras=cams, default_material=mat)
    d = _decide(mesh, scene)
    assert 0.05 < d.highlight.mean() < 0.95        # both outcomes occur
    # sample positions and their normalized interpolated normals
    i, j = np.meshgrid(np.arange(21), np.arange(21), indexing="ij")
    m = i + j <= 20
    lam = np.stack([i[m], j[m], 20 - i[m] - j[m]], axis=1) / 20
    pos = np.einsum("sc,fck->fsk", lam, tri)
    nrm = _unit(np.einsum("sc,fck->fsk", lam, cn))
    worst = np.zeros(f)
    for cam in cams:
        total = np.zeros(pos.shape[:2])
        v = (_unit(cam.position - pos) if cam.projection == "perspective"
             else np.broadcast_to(-cam.view_direction, pos.shape))
        for li in lights:
            l = (_unit(li.position - pos) if isinstance(li, PointLight)
                 else np.broadcast_to(-li.direction, pos.shape))
            hn = np.einsum("fsk,fsk->fs", _unit(l + v), nrm)
            total += mat.ks * li.intensity * np.maximum(hn, 0) ** mat.shininess
        worst = np.maximum(worst, total.max(axis=1))
    assert np.all(worst[~d.highlight] < scene.specular_abs_level)


def test_corner_normals_override_is_what_the_highlight_test_reads():
    mesh = _mesh(np.tile([0, 0, 1.0], (1, 3, 1)))          # flat, H.n = 1 overhead
    scene = Scene(lights=(DirectionalLight(direction=[-1, 0, 1]),), cameras=(OVERHEAD_ORTHO,),
                  default_material=SHINY)
    crit = face_criteria(TILTED[None])
    assert not decide_normalize(crit, scene=scene, mesh=mesh).highlight[0]
    # normals tipped toward H = normalize((1,0,-1)/sqrt2 + (0,0,1)): H is inside their cone
    h = _unit(np.array([1 / np.sqrt(2), 0, 1 - 1 / np.sqrt(2)]))
    tipped = _unit(TILTED - [0, 0, 1] + h)
    d = decide_normalize(face_criteria(tipped[None]), scene=scene, mesh=mesh, corner_normals=tipped[None])
    assert d.highlight.tolist() == [True] and d.normalize.tolist() == [True]


def _sampled_specular_worst(mesh, scene, mat, k=8):
    """Worst sampled specular term per face (positions and their normalized interpolated normals)."""
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    m = i + j <= k
    lam = np.stack([i[m], j[m], k - i[m] - j[m]], axis=1) / k
    tri = mesh.vertices[mesh.faces]
    pos = np.einsum("sc,fck->fsk", lam, tri)
    nrm = _unit(np.einsum("sc,fck->fsk", lam, mesh.corner_normals))
    worst = np.zeros(mesh.n_faces)
    for cam in scene.cameras:
        v = (_unit(cam.position - pos) if cam.projection == "perspective"
             else np.broadcast_to(-cam.view_direction, pos.shape))
        total = np.zeros(pos.shape[:2])
        for li in scene.lights:
            l = (_unit(li.position - pos) if isinstance(li, PointLight)
                 else np.broadcast_to(-li.direction, pos.shape))
            hn = np.einsum("fsk,fsk->fs", _unit(l + v), nrm)
            total += mat.ks * li.intensity * np.maximum(hn, 0) ** mat.shininess
        worst = np.maximum(worst, total.max(axis=1))
    return worst


def test_real_mesh_highlight_free_faces_have_no_visible_highlight(shared_meshes):
    import meshtool
    mesh = meshtool.load(shared_meshes / "obj" / "common-3d-test-models" / "spot.obj")
    c = mesh.vertices.mean(axis=0)
    r = float(np.ptp(mesh.vertices, axis=0).max())
    mat = Material(ks=0.5, shininess=64)
    scene = Scene(lights=(PointLight(position=c + [r, r, r]), DirectionalLight(direction=[0, -1, -1])),
                  cameras=(Camera(position=c + [0, 0.3 * r, 2.5 * r], target=c),
                           Camera(position=c + [2.5 * r, 0, 0], target=c, projection="orthographic")),
                  default_material=mat)
    d = _decide(mesh, scene)
    crit = face_criteria(mesh.corner_normals)
    diffuse_skip = np.isfinite(crit.eta) & (crit.eta <= 0.005) & ~mesh.face_degenerate
    assert 0.02 < d.highlight.mean() < 0.9
    worst = _sampled_specular_worst(mesh, scene, mat)
    assert np.all(worst[~d.highlight] < scene.specular_abs_level)
    # the guard only ever adds normalization, and only on faces with a possible highlight
    assert np.all(d.normalize >= ~diffuse_skip)
    assert np.all(d.highlight[d.normalize & diffuse_skip])
    # the highlight test vetoes far fewer faces than the view-independent rule
    vi = _decide(mesh, Scene(lights=scene.lights, any_view=True, default_material=mat))
    assert np.all(vi.normalize >= d.normalize)
    assert vi.normalize.sum() > d.normalize.sum()


def test_bad_arguments_raise_bad_parameter_error():
    from meshtool.errors import BadParameterError
    mesh = _mesh([TILTED] * 2)
    crit = face_criteria(mesh.corner_normals)
    with pytest.raises(BadParameterError, match="unknown criterion 'etta'"):
        decide_normalize(crit, criterion="etta")
    with pytest.raises(BadParameterError, match="criteria have 1 faces but the mesh has 2"):
        decide_normalize(face_criteria(TILTED[None]), mesh=mesh, scene=Scene())
    with pytest.raises(BadParameterError, match=r"corner_normals must have shape \(2, 3, 3\)"):
        decide_normalize(crit, mesh=mesh, scene=Scene(), corner_normals=TILTED[None])


def _random_scene_mesh(seed, n=120):
    rng = np.random.default_rng(seed)
    c = rng.uniform(-1, 1, size=(n, 3))
    tri = c[:, None, :] + 0.1 * rng.normal(size=(n, 3, 3))
    fn = _unit(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    cn = _unit(fn[:, None, :] + 0.03 * rng.normal(size=(n, 3, 3)))
    mesh = Mesh(vertices=tri.reshape(-1, 3), faces=np.arange(3 * n).reshape(n, 3), corner_normals=cn)
    lights = (PointLight(position=rng.normal(size=3) * 2, intensity=float(rng.uniform(0.2, 1))),
              DirectionalLight(direction=rng.normal(size=3)))
    cams = (Camera(position=rng.normal(size=3) * 3, target=[0, 0, 0]),
            Camera(position=rng.normal(size=3) * 3, target=[0, 0, 0], projection="orthographic"))
    return mesh, lights, cams


@pytest.mark.parametrize("seed", range(6))
def test_guard_is_monotone_in_budgets_level_lights_and_ks(seed):
    mesh, lights, cams = _random_scene_mesh(seed)
    mat = Material(ks=0.3, shininess=20)

    def run(**kw):
        base = dict(lights=lights, cameras=cams, default_material=mat, specular_budget=0.005)
        base.update(kw)
        return _decide(mesh, Scene(**base), threshold=0.02)

    ref = run()
    assert 0 < ref.highlight.sum() < mesh.n_faces
    # a larger specular budget or absolute level never adds normalization or highlights
    looser = run(specular_budget=0.05)
    assert np.all(looser.normalize <= ref.normalize) and np.all(looser.highlight == ref.highlight)
    higher = run(specular_abs_level=0.05)
    assert np.all(higher.highlight <= ref.highlight) and np.all(higher.normalize <= ref.normalize)
    # fewer lights or cameras never add highlights
    for fewer in (dict(lights=lights[:1]), dict(lights=lights[1:]), dict(cameras=cams[:1]),
                  dict(cameras=cams[1:])):
        d = run(**fewer)
        assert np.all(d.highlight <= ref.highlight) and np.all(d.normalize <= ref.normalize)
    # a shinier-but-dimmer ks never adds highlights; a brighter ks never removes them
    assert np.all(run(default_material=Material(ks=0.03, shininess=20)).highlight <= ref.highlight)
    assert np.all(run(default_material=Material(ks=3.0, shininess=20)).highlight >= ref.highlight)
    # the view-independent rule is the most conservative of all
    vi = run(any_view=True)
    assert np.all(vi.normalize >= ref.normalize) and np.all(vi.highlight >= ref.highlight)


def test_guard_is_invariant_under_a_rigid_motion():
    mesh, lights, cams = _random_scene_mesh(99)
    rng = np.random.default_rng(5)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    t = rng.normal(size=3)
    moved = Mesh(vertices=mesh.vertices @ q.T + t, faces=mesh.faces, corner_normals=mesh.corner_normals @ q.T)
    mlights = (PointLight(position=lights[0].position @ q.T + t, intensity=lights[0].intensity),
               DirectionalLight(direction=lights[1].direction @ q.T))
    mcams = tuple(Camera(position=c.position @ q.T + t, target=c.target @ q.T + t, up=c.up @ q.T,
                         projection=c.projection) for c in cams)
    mat = Material(ks=0.3, shininess=20)
    a = _decide(mesh, Scene(lights=lights, cameras=cams, default_material=mat))
    b = _decide(moved, Scene(lights=mlights, cameras=mcams, default_material=mat))
    # (no value of this seed sits within rounding of a threshold, so the flags are identical)
    assert 0 < a.highlight.sum() < mesh.n_faces
    np.testing.assert_array_equal(a.highlight, b.highlight)
    np.testing.assert_array_equal(a.normalize, b.normalize)


def test_nan_material_values_are_treated_conservatively():
    mesh = _mesh(TILTED)
    for mat in (Material(ks=float("nan"), shininess=64), Material(ks=0.5, shininess=float("nan"))):
        for scene in (Scene(lights=(SUN_OVERHEAD,), cameras=(OVERHEAD_ORTHO,), default_material=mat),
                      Scene(lights=(SUN_OVERHEAD,), any_view=True, default_material=mat)):
            d = _decide(mesh, scene)
            assert d.normalize.tolist() == [True] and d.highlight.tolist() == [True]


def test_light_or_eye_on_the_face_is_conservative_not_an_error():
    centroid = TRI.mean(axis=0)
    for scene in (Scene(lights=(PointLight(position=centroid),), cameras=(OVERHEAD_PERSP,),
                        default_material=SHINY),
                  Scene(lights=(SUN_OVERHEAD,), cameras=(Camera(position=centroid, target=[0, 0, -1]),),
                        default_material=SHINY),
                  # light straight behind the orthographic viewer: L = -V, H undefined
                  Scene(lights=(DirectionalLight(direction=[0, 0, 1]),), cameras=(OVERHEAD_ORTHO,),
                        default_material=SHINY)):
        d = _decide(_mesh(TILTED), scene)
        assert d.highlight.tolist() == [True] and d.normalize.tolist() == [True]


def test_merge_effects_adds_face_counts_and_keeps_scene_counts():
    from meshtool.guard import merge_effects
    a = {"diffuse": 0.5, "n_specular_faces": 3, "n_lights": 2, "n_cameras": 1,
         "n_varying_h": 2, "rule": "highlight_test"}
    b = {"diffuse": 0.25, "n_specular_faces": 4, "n_lights": 2, "n_cameras": 1,
         "n_varying_h": 2, "rule": "none"}
    m = merge_effects([a, b, {}])
    assert m == {"diffuse": 0.75, "n_specular_faces": 7, "n_lights": 2, "n_cameras": 1,
                 "n_varying_h": 4, "rule": "highlight_test+none"}
    assert isinstance(m["n_specular_faces"], int)
    assert merge_effects([m, a])["rule"] == "highlight_test+none"


def test_gltf_of_several_primitives_reports_the_scene_once(shared_meshes, tmp_path):
    """A glTF baked primitive by primitive: lights and cameras of the scene are counted once."""
    from meshtool.bake import BakeParameters, bake_file
    src = shared_meshes / "gltf" / "OrientationTest-glTF-Binary" / "OrientationTest.glb"
    scene = Scene(lights=(DirectionalLight(direction=(0, 0, -1)), PointLight(position=(0, 9, 9))),
                  cameras=(Camera(position=(0, 0, 30), target=(0, 0, 0)),),
                  default_material=Material(kd=0.7, ks=0.5, shininess=64))
    stats = bake_file(src, tmp_path / "o.glb", params=BakeParameters(), fmt="glb",
                      scene=scene).stats
    eff = stats["effects"]
    assert eff["n_lights"] == 2 and eff["n_cameras"] == 1
    assert "highlight_test" in eff["rule"].split("+")
    assert eff["n_highlight_faces"] == stats["faces_highlight"]


def test_undefined_and_degenerate_faces_facing_away_from_every_light_may_highlight():
    """A face the guard cannot evaluate gets highlight = 1 even where its normals face away
    from every light: a degenerate face (repeated vertex) with the tilted normals, and a face
    with a NaN corner normal, next to a valid face with the same normals under the same lights
    below its horizon (no highlight there). All three are specular; the two undefined ones
    normalize."""
    nan = TILTED.copy()
    nan[2] = np.nan
    verts = np.vstack([TRI, [[2, 0, 0], [2, 0, 0], [3, 1, 0]]])
    faces = np.array([[0, 1, 2], [3, 4, 5], [0, 1, 2]])         # face 1: repeated vertex
    mesh = _mesh([TILTED, TILTED, nan], vertices=verts, faces=faces)
    assert mesh.face_degenerate.tolist() == [False, True, False]
    for scene in (Scene(lights=(DirectionalLight(direction=[-1, 0, 1]),
                                DirectionalLight(direction=[0, -1, 1])),
                        cameras=(OVERHEAD_ORTHO,), default_material=SHINY),
                  Scene(lights=(PointLight(position=[5, 0.3, -1]),), cameras=(OVERHEAD_PERSP,),
                        default_material=SHINY)):
        d = _decide(mesh, scene)
        assert d.highlight.tolist() == [False, True, True]
        assert d.normalize.tolist() == [False, True, True]
        assert d.effects["n_highlight_faces"] == 2
