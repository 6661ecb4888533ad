"""Reference renderer on OpenGL: draw a baked mesh the way a renderer would, on a real GPU
or on Mesa's CPU rasterizer (llvmpipe), and read the image back.

What it reads is what a renderer reads from the baked file (docs/schema.md):

- glTF / GLB, "split" layout: the primitives with ``extras.meshtool.normalize`` true and
  false, which share one vertex buffer (the file's POSITION and NORMAL accessors) and have
  their own index buffers; each is drawn with its own program (:data:`NORMALIZE`,
  :data:`SKIP`), under its node's world matrix and its material.
- PLY: the vertices with their normals, and the ``normalize`` face property: the faces are
  grouped into two index buffers, one draw each.
- Any other mesh (not baked, portable glTF layout, flags computed): :func:`asset_from_mesh`,
  three vertices per face (the corner normals), the same two draws.

The per-face variant (:data:`PER_FACE`) draws each vertex buffer's faces in one call and reads
the flag per triangle from a bit buffer indexed by ``gl_PrimitiveID`` (in the source order
where the file gives it: a split primitive holds its faces in another order).

Tier classes (issue 16; :mod:`meshtool.render.tiers`): a PLY's ``tier`` face property, a split
glTF's primitives with ``extras.meshtool.tier``, or ``asset_from_mesh(..., tiers=)``. Each class
is drawn with its own program (:data:`TIER`, the class's method compiled in); the per-face
variant (:data:`PER_FACE_TIER`) reads the class's method code per triangle from a byte buffer
indexed by ``gl_PrimitiveID``.

The shaders are ``meshtool/render/glsl/mesh.vert`` and ``phong.frag`` (one source, the mode
chosen by a ``#define``), commented for a renderer author to copy. Shading is the software
renderer's Blinn-Phong (:mod:`meshtool.render.shade`): ambient, directional and point
lights, diffuse and specular, per-draw material, float32. ``moderngl`` is imported only when
a context is created; an EGL context needs ``libEGL`` and a driver (Mesa's llvmpipe where
there is no GPU).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import BadFileError, BadParameterError, MeshtoolError, ResourceError

__all__ = ["GLAsset", "GLDraw", "GLImage", "GLDrawing", "SKIP", "NORMALIZE", "PER_FACE", "TIER",
           "PER_FACE_TIER", "GL_METHOD_CODE", "VARIANTS", "gl_available", "create_context",
           "shader_source", "view_projection", "read_gl_asset", "asset_from_mesh", "render_gl",
           "agreement"]

#: ``MESHTOOL_MODE`` of ``phong.frag``: skip group, normalize group, per-face flag buffer,
#: one tier class (``MESHTOOL_TIER``: its method code), per-face class buffer.
SKIP, NORMALIZE, PER_FACE, TIER, PER_FACE_TIER = 0, 1, 2, 3, 4
#: ``METHOD_*`` codes of ``phong.frag``.
GL_METHOD_CODE = {"none": 0, "newton": 1, "taylor": 2, "exact": 3, "rsqrt": 4}
#: Draw variants of :func:`render_gl`: "split" (two programs, one draw per group),
#: "per-face" (one program, one draw per vertex buffer, flags by gl_PrimitiveID).
VARIANTS = ("split", "per-face")
#: Size of the light arrays in ``phong.frag``.
MAX_LIGHTS = 16
#: OpenGL version the shaders need (shader storage buffers, for the per-face variant).
GL_REQUIRE = 430


@dataclass(frozen=True, eq=False)
class GLDraw:
    """One indexed draw.

    Attributes
    ----------
    buffer : int
        Index into :attr:`GLAsset.buffers` (the shared vertex buffer).
    triangles : (n, 3) uint32
        Indices into that buffer, in the order of the index buffer drawn.
    normalize : bool
        The group's flag: True draws with the normalizing program.
    model : (4, 4) float64
        World matrix (column vectors).
    kd, ks, shininess : float
        The draw's material (:func:`meshtool.scene.face_materials`' rules).
    group : hashable
        Draws with the same group (same buffer, matrix and material: the two halves of one
        source primitive instance) are merged into one draw by the per-face variant.
    source_faces : (n,) int64 or None
        Position of each triangle in the source face order of its group (PLY: the file's face
        index; glTF: the source primitive's, from ``extras.meshtool`` ``face_order``); the
        per-face variant draws in this order. None: the index buffer order is kept.
    faces : (n,) int64 or None
        Index of each triangle in the face order of ``meshtool.load(path)`` (the software
        renderer's face ids), for :func:`render_gl`'s ``face_ids``.
    tier : str or None
        The class's method (a key of :data:`GL_METHOD_CODE`) when the asset has tier classes:
        the draw's program applies it; None: ``normalize`` decides.
    """

    buffer: int
    triangles: np.ndarray
    normalize: bool
    model: np.ndarray
    kd: float
    ks: float
    shininess: float
    group: object
    source_faces: np.ndarray | None = None
    faces: np.ndarray | None = None
    tier: str | None = None

    @property
    def method(self) -> str:
        """The method the split variant draws these faces with."""
        return self.tier if self.tier is not None else ("exact" if self.normalize else "none")


@dataclass(frozen=True, eq=False)
class GLAsset:
    """What the GL renderer draws: vertex buffers and draws.

    Attributes
    ----------
    buffers : list of (positions (V, 3) float32, normals (V, 3) float32)
    draws : list of GLDraw
    world_vertices : (N, 3) float64
        Every buffer's positions under every draw's matrix (for fitting the camera and the
        depth range exactly as the software renderer does on the loaded mesh).
    source : str
        "ply", "gltf-split" or "mesh".
    path : str or None
    tier_methods : tuple of str or None
        The methods of the classes when the draws carry tier classes, else None.
    """

    buffers: list
    draws: list
    world_vertices: np.ndarray
    source: str
    path: str | None = None
    tier_methods: tuple | None = None

    def faces_by_method(self) -> dict:
        """{method: number of faces drawn with it by the split variant}."""
        out: dict = {}
        for d in self.draws:
            out[d.method] = out.get(d.method, 0) + len(d.triangles)
        return out

    @property
    def n_faces(self) -> int:
        return int(sum(len(d.triangles) for d in self.draws))

    @property
    def n_faces_normalize(self) -> int:
        return int(sum(len(d.triangles) for d in self.draws if d.normalize))


@dataclass(frozen=True, eq=False)
class GLImage:
    """A GL rendering read back.

    Attributes
    ----------
    intensity : (H, W) float32
        Shaded intensity (1 = white, not clamped), row 0 at the top like the software
        renderer; 0 where nothing is drawn.
    covered : (H, W) bool
        Pixels where some triangle was drawn (depth < 1).
    renderer : str
        ``GL_RENDERER`` (e.g. "llvmpipe (LLVM 15.0.6, 256 bits)" or a GPU's name).
    variant : str ("split", "per-face", or "exact" / "none" when forced)
    draw_calls : int; camera : Camera
    face_id : (H, W) int64 or None
        With ``render_gl(face_ids=True)``: the triangle drawn at each pixel, in the face
        order of ``meshtool.load`` (the software renderer's ``face_id``), -1 where none.
    """

    intensity: np.ndarray
    covered: np.ndarray
    renderer: str
    variant: str
    draw_calls: int
    camera: object = None
    face_id: np.ndarray | None = None
    timings: dict = field(default_factory=dict)


# ------------------------------------------------------------------------------ context
def create_context():
    """A standalone (headless) EGL context with OpenGL 4.3.

    Raises
    ------
    ResourceError
        moderngl is not installed, or no EGL context can be created (no ``libEGL``, no
        driver, an OpenGL below 4.3); the message says which and what to install.
    """
    try:
        import moderngl
    except ImportError:
        raise ResourceError("the GL backend needs moderngl: pip install 'moderngl>=5.8' "
                            "(in meshtool's [test] extra)") from None
    try:
        return moderngl.create_standalone_context(backend="egl", require=GL_REQUIRE)
    except Exception as exc:  # noqa: BLE001 - moderngl/glcontext raise plain Exceptions
        raise ResourceError(
            f"cannot create an OpenGL {GL_REQUIRE // 100}.{GL_REQUIRE // 10 % 10} EGL context "
            f"({type(exc).__name__}: {str(exc).strip() or 'no detail'}); on Debian/Ubuntu "
            "without a GPU install Mesa's EGL: apt-get install libegl1 libegl-mesa0 "
            "libgl1-mesa-dri libgbm1") from None


def gl_available() -> str | None:
    """The GL renderer string when an EGL context with OpenGL 4.3 can be created, else None."""
    try:
        ctx = create_context()
    except ResourceError:
        return None
    try:
        return str(ctx.info.get("GL_RENDERER"))
    finally:
        ctx.release()


def shader_source(name: str, mode: int | None = None, tier: str | None = None) -> str:
    """GLSL source of ``glsl/NAME`` shipped with meshtool; with ``mode``, a
    ``#define MESHTOOL_MODE mode`` inserted after the ``#version`` line, and with ``tier`` (a
    method name, for :data:`TIER`) ``#define MESHTOOL_TIER code``."""
    text = resources.files("meshtool.render").joinpath("glsl", name).read_text(encoding="utf-8")
    if mode is None:
        return text
    first, rest = text.split("\n", 1)
    extra = "" if tier is None else f"#define MESHTOOL_TIER {GL_METHOD_CODE[tier]}\n"
    return f"{first}\n#define MESHTOOL_MODE {int(mode)}\n{extra}{rest}"


def view_projection(cam, size, sphere) -> np.ndarray:
    """(4, 4) float64 projection @ view of the software renderer's camera.

    The same frame (:func:`meshtool.render.camera._basis`), field of view / orthographic
    height and near / far planes around the bounding sphere ``(centre, radius)`` as
    :func:`meshtool.render.camera.project`, in OpenGL's conventions (eye looks down -z,
    clip-space depth -1 .. 1, y up: the image read back is flipped to the renderer's
    row 0 = top).
    """
    from .camera import _basis

    c, r = sphere
    f, s, u = _basis(cam)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = s, u, -f
    view[:3, 3] = -view[:3, :3] @ np.asarray(cam.position, np.float64)
    dc = float((np.asarray(c) - cam.position) @ f)
    far = dc + 1.01 * r
    w, h = size
    proj = np.zeros((4, 4))
    if cam.projection == "orthographic":
        oh = cam.ortho_height if cam.ortho_height else 2.1 * r
        near = dc - 1.01 * r
        proj[0, 0] = 1 / (oh * w / h / 2)
        proj[1, 1] = 1 / (oh / 2)
        proj[2, 2] = -2 / max(far - near, 1e-300)
        proj[2, 3] = -(far + near) / max(far - near, 1e-300)
        proj[3, 3] = 1
    elif cam.projection == "perspective":
        near = max(dc - 1.01 * r, 1e-4 * max(dc, r))
        t = np.tan(np.radians(cam.fov_deg) / 2)
        proj[0, 0] = 1 / (t * w / h)
        proj[1, 1] = 1 / t
        proj[2, 2] = -(far + near) / (far - near)
        proj[2, 3] = -2 * far * near / (far - near)
        proj[3, 2] = -1
    else:
        raise BadParameterError(f"unknown camera projection {cam.projection!r}")
    return proj @ view


# ------------------------------------------------------------------------------ assets
def _scene_for_materials(scene):
    from ..scene import DEFAULT_SCENE
    return None if scene is None or scene is DEFAULT_SCENE else scene


def _normal_matrix(model) -> np.ndarray:
    """inverse transpose of the 3x3, divided by its uniform scale (keeps unit normals unit
    under rotation x uniform scale; see mesh.vert)."""
    m3 = np.asarray(model, np.float64)[:3, :3]
    try:
        nm = np.linalg.inv(m3).T
    except np.linalg.LinAlgError:
        return np.full((3, 3), np.nan)
    det = abs(float(np.linalg.det(nm)))
    return nm / np.cbrt(det) if det > 0 else nm


def _world(positions, model):
    m = np.asarray(model, np.float64)
    return np.asarray(positions, np.float64) @ m[:3, :3].T + m[:3, 3]


def _split_by_flag(buffer, triangles, flags, material, group, source_faces, tiers=None):
    """The draws of one set of faces: normalize group first, then skip; with ``tiers``
    (FaceTiers of these faces) one draw per class in use, the costliest first."""
    kd, ks, sh = (float(x) for x in material)
    if tiers is None:
        groups = [(flags == want, want, None) for want in (True, False)]
    else:
        groups = [(tiers.tier == k, name != "none", name)
                  for k, name in reversed(list(enumerate(tiers.methods)))]
    out = []
    for mask, normalize, tier in groups:
        sel = np.flatnonzero(mask)
        if len(sel):
            out.append(GLDraw(buffer=buffer, triangles=triangles[sel].astype(np.uint32),
                              normalize=normalize, model=np.eye(4), kd=kd, ks=ks, shininess=sh,
                              group=group, source_faces=source_faces[sel],
                              faces=source_faces[sel], tier=tier))
    return out


def _read_ply_asset(path: Path, scene) -> GLAsset | None:
    from ..scene import Material
    from .flags import flag_values, read_ply
    from .tiers import read_ply_tiers

    ply = read_ply(path)
    if "face" not in ply or "vertex" not in ply:
        return None
    fnames = ply["face"].data.dtype.names
    vnames = ply["vertex"].data.dtype.names
    tiers = read_ply_tiers(path, ply)
    if ("normalize" not in fnames and tiers is None) or not {"nx", "ny", "nz"} <= set(vnames):
        return None
    v = ply["vertex"].data
    pos = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float32)
    nrm = np.stack([v["nx"], v["ny"], v["nz"]], axis=1).astype(np.float32)
    idx = ply["face"]["vertex_indices"]
    try:
        tri = np.asarray(np.stack(idx) if idx.dtype == object else idx, dtype=np.int64)
    except ValueError:
        tri = np.zeros((0, 0))
    if tri.ndim != 2 or tri.shape[1] != 3:
        raise BadFileError("the GL backend draws triangle PLYs only", path)
    if len(tri) and (tri.min() < 0 or tri.max() >= len(pos)):
        raise BadFileError("a face index is outside the vertex list", path)
    flags = flag_values(ply["face"]["normalize"]) if "normalize" in fnames else None
    if tiers is not None and len(tiers.tier) != len(tri):  # pragma: no cover - plyfile checks
        raise BadFileError("the tier property does not have one value per face", path)
    named = {} if scene is None else scene.materials
    mat = named.get(path.stem) or (Material() if scene is None else scene.default_material)
    draws = _split_by_flag(0, tri, flags, (mat.kd, mat.ks, mat.shininess), 0,
                           np.arange(len(tri), dtype=np.int64), tiers)
    return GLAsset(buffers=[(pos, nrm)], draws=draws, world_vertices=pos.astype(np.float64),
                   source="ply", path=str(path),
                   tier_methods=None if tiers is None else tiers.methods)


def _face_orders(mesh_json) -> dict:
    """{source primitive: (F,) uint32 face_order} from a split mesh's ``extras.meshtool``."""
    import base64

    ex = mesh_json.get("extras") if isinstance(mesh_json, dict) else None
    mt = ex.get("meshtool") if isinstance(ex, dict) else None
    out = {}
    for rec in (mt.get("primitives") or []) if isinstance(mt, dict) else []:
        try:
            order = np.frombuffer(base64.b64decode(rec["face_order"]), dtype="<u4")
            out[int(rec["source_primitive"])] = order.astype(np.int64)
        except (KeyError, TypeError, ValueError):
            continue
    return out


def _read_split_asset(path: Path, scene) -> GLAsset | None:
    from ..gltf import mesh_instances, primitive_triangles, read_accessor, read_document
    from ..gltf.materials import material_infos
    from ..scene import gltf_material

    doc = read_document(path)
    raw_meshes = doc.items("meshes")
    if not any(isinstance((p.get("extras") or {}).get("meshtool"), dict)
               and (isinstance(p["extras"]["meshtool"].get("normalize"), bool)
                    or "tier" in p["extras"]["meshtool"])
               for m in raw_meshes if isinstance(m, dict)
               for p in (m.get("primitives") or []) if isinstance(p, dict)
               and isinstance(p.get("extras"), dict)):
        return None
    from .tiers import _gltf_tier_names, gltf_tier_methods
    tier_names = _gltf_tier_names(path)
    tier_methods = gltf_tier_methods(tier_names.values()) if tier_names else None
    scene_m = _scene_for_materials(scene)
    mat_info = material_infos(doc.json)
    buffers, buffer_of, tri_cache = [], {}, {}
    draws, world = [], []
    world_seen = set()
    n_loaded = 0                              # faces before this primitive in meshtool.load
    for inst in mesh_instances(doc.json, doc.path):
        node_index, m = inst.node, inst.matrix
        raw = raw_meshes[inst.mesh]
        orders = _face_orders(raw)
        offsets: dict = {}                    # source primitive -> faces drawn so far
        for pi, prim in enumerate(raw.get("primitives") or []):
            if prim.get("mode", 4) not in (4, 5, 6):
                continue
            ex = prim.get("extras")
            mt = ex.get("meshtool") if isinstance(ex, dict) else None
            flag = mt.get("normalize") if isinstance(mt, dict) else None
            tier = tier_names.get((inst.mesh, pi)) if tier_methods else None
            if tier_methods and tier is None:
                tier = "exact"                # a primitive without a class: the safe side
            if not isinstance(flag, bool) and tier is not None:
                flag = tier != "none"
            if not isinstance(flag, bool):
                raise BadFileError(f"mesh {inst.mesh} primitive {pi} has no meshtool "
                                   "normalize flag (not a split bake?)", path)
            if prim.get("targets") and any(inst.weights or []):
                raise BadFileError(f"mesh {inst.mesh} has morph targets with non-zero "
                                   "weights, which the GL backend does not apply", path)
            attrs = prim.get("attributes") or {}
            key = (attrs.get("POSITION"), attrs.get("NORMAL"))
            if attrs.get("NORMAL") is None:
                raise BadFileError(f"mesh {inst.mesh} primitive {pi} has no NORMAL", path)
            if key not in buffer_of:
                pos = read_accessor(doc, attrs["POSITION"]).astype(np.float32)
                nrm = read_accessor(doc, attrs["NORMAL"]).astype(np.float32)
                buffer_of[key] = len(buffers)
                buffers.append((pos, nrm))
            b = buffer_of[key]
            if (b, node_index) not in world_seen:
                world_seen.add((b, node_index))
                world.append(_world(buffers[b][0], m))
            tkey = (prim.get("indices"), prim.get("mode", 4), attrs.get("POSITION"))
            if tkey not in tri_cache:
                tri_cache[tkey] = primitive_triangles(doc, prim).astype(np.uint32)
            tri = tri_cache[tkey]
            src = int(mt.get("source_primitive", pi))
            start = offsets.get(src, 0)
            offsets[src] = start + len(tri)
            order = orders.get(src)
            sf = order[start:start + len(tri)] if order is not None and \
                len(order) >= start + len(tri) else None
            mi_ = prim.get("material")
            info = mat_info[mi_] if isinstance(mi_, int) and 0 <= mi_ < len(mat_info) else None
            mat, _ = gltf_material(info, str(raw.get("name") or ""), scene_m)
            draws.append(GLDraw(buffer=b, triangles=tri, normalize=flag, model=m,
                                kd=float(mat.kd), ks=float(mat.ks), shininess=float(mat.shininess),
                                group=(node_index, inst.mesh, src), source_faces=sf,
                                faces=np.arange(n_loaded, n_loaded + len(tri)), tier=tier))
            n_loaded += len(tri)
    if not draws:
        raise BadFileError("the default scene has no triangle primitives", path)
    return GLAsset(buffers=buffers, draws=draws, world_vertices=np.concatenate(world),
                   source="gltf-split", path=str(path), tier_methods=tier_methods)


def read_gl_asset(path, *, scene=None) -> GLAsset | None:
    """The draws of a baked file, read as a renderer reads them (see the module doc).

    Parameters
    ----------
    path : PLY with a ``normalize`` (or ``tier``) face property, or glTF / GLB in the split
        layout (primitives with ``extras.meshtool.normalize`` or ``.tier``)
    scene : Scene, optional
        For the materials (by file stem for a PLY; glTF: by mesh name, material name, or
        derived from metallic-roughness, as :func:`meshtool.scene.face_materials`).

    Returns
    -------
    GLAsset, or None when the file carries no flags in these forms (not baked, or the
    portable glTF layout: use :func:`asset_from_mesh`).

    Raises
    ------
    BadFileError
        The file cannot be parsed, or holds what the GL path does not draw.
    """
    p = Path(path)
    ext = p.suffix.lower()
    if ext == ".ply":
        return _read_ply_asset(p, _scene_for_materials(scene))
    if ext in (".gltf", ".glb"):
        return _read_split_asset(p, scene)
    return None


def asset_from_mesh(mesh, normalize, *, scene=None, tiers=None) -> GLAsset:
    """Draws of an in-memory mesh: three vertices per face (its corner normals), one draw per
    (material, flag) group, in world space.

    Parameters
    ----------
    mesh : meshtool.mesh.Mesh
    normalize : (F,) bool (may be None with ``tiers``: anything but ``none`` normalizes)
    scene : Scene, optional (materials, :func:`meshtool.scene.face_materials`)
    tiers : FaceTiers, optional
        Tier classes (:mod:`meshtool.render.tiers`): one draw per (material, class) instead.
    """
    from ..scene import face_materials
    from .tiers import as_face_tiers

    n = mesh.n_faces
    if tiers is not None:
        tiers = as_face_tiers(tiers, n, path=mesh.path)
        if normalize is None:
            normalize = tiers.face_method != "none"
    flags = np.asarray(normalize, dtype=bool)
    if flags.shape != (n,):
        raise BadParameterError(f"normalize flags must have shape ({n},), got {flags.shape}",
                                mesh.path)
    pos = np.asarray(mesh.vertices, np.float32)[mesh.faces].reshape(-1, 3)
    nrm = np.asarray(mesh.corner_normals, np.float32).reshape(-1, 3)
    tri = np.arange(3 * n, dtype=np.int64).reshape(n, 3)
    fm = face_materials(mesh, _scene_for_materials(scene))
    rows = np.stack([fm.kd, fm.ks, fm.shininess], axis=1)
    mats, which = np.unique(rows, axis=0, return_inverse=True)
    which = which.reshape(-1)
    draws = []
    for g, mat in enumerate(mats):                       # a loop over materials, not faces
        sel = np.flatnonzero(which == g)
        part = None if tiers is None else type(tiers)(tier=tiers.tier[sel], methods=tiers.methods)
        draws += _split_by_flag(0, tri[sel], flags[sel], mat, g, sel, part)
    return GLAsset(buffers=[(pos, nrm)], draws=draws,
                   world_vertices=np.asarray(mesh.vertices, np.float64), source="mesh",
                   path=None if mesh.path is None else str(mesh.path),
                   tier_methods=None if tiers is None else tiers.methods)


# ------------------------------------------------------------------------------ drawing
def _per_face_draws(asset: GLAsset):
    """Merge each group's draws into one; returns [(draw, codes (n,) uint8)]: the
    :data:`GL_METHOD_CODE` of each face's method, in the order of the merged index buffer
    (the source order where every part knows it)."""
    groups: dict = {}
    for d in asset.draws:
        groups.setdefault(d.group, []).append(d)
    out = []
    for parts in groups.values():
        tri = np.concatenate([d.triangles for d in parts])
        flags = np.concatenate([np.full(len(d.triangles), GL_METHOD_CODE[d.method], np.uint8)
                                for d in parts])
        faces = None
        if all(d.faces is not None for d in parts):
            faces = np.concatenate([d.faces for d in parts])
        if all(d.source_faces is not None for d in parts):
            order = np.argsort(np.concatenate([d.source_faces for d in parts]), kind="stable")
            tri, flags = tri[order], flags[order]
            faces = None if faces is None else faces[order]
        d0 = parts[0]
        out.append((GLDraw(buffer=d0.buffer, triangles=tri,
                           normalize=bool(np.all(flags != GL_METHOD_CODE["none"])),
                           model=d0.model, kd=d0.kd, ks=d0.ks, shininess=d0.shininess,
                           group=d0.group, faces=faces), flags))
    return out


def _set_lights(prog, scene, eye_view):
    from ..scene import DirectionalLight, PointLight

    dirs = [l for l in scene.lights if isinstance(l, DirectionalLight)]
    pts = [l for l in scene.lights if isinstance(l, PointLight)]
    if len(dirs) + len(pts) < len(scene.lights):
        raise BadParameterError("the GL backend draws directional and point lights only")
    if len(dirs) > MAX_LIGHTS or len(pts) > MAX_LIGHTS:
        raise BadParameterError(f"the GL backend draws at most {MAX_LIGHTS} directional and "
                                f"{MAX_LIGHTS} point lights")
    dl = []
    for l in dirs:
        d = np.asarray(l.direction, np.float64)
        nd = np.linalg.norm(d)
        if not np.isfinite(nd) or nd == 0:
            raise BadParameterError("directional light has a zero or non-finite direction")
        dl.append(-d / nd)
    arrays = {"dir_l": np.array(dl).reshape(-1, 3), "dir_i": [l.intensity for l in dirs],
              "pt_pos": np.array([np.asarray(l.position, np.float64) for l in pts]).reshape(-1, 3),
              "pt_i": [l.intensity for l in pts]}
    for name, rows in arrays.items():
        rows = np.asarray(rows, np.float64)
        if name in prog and len(rows):
            a = np.zeros((MAX_LIGHTS,) + rows.shape[1:], np.float32)
            a[:len(rows)] = rows
            prog[name].write(a.tobytes())
    eye, view_dir, ortho = eye_view
    scalars = {"n_dir": len(dirs), "n_point": len(pts), "ambient": float(scene.ambient),
               "eye": tuple(float(x) for x in eye), "view_dir": tuple(float(x) for x in view_dir),
               "orthographic": bool(ortho)}
    for name, value in scalars.items():
        if name in prog:
            prog[name].value = value


def _set_draw(prog, d: GLDraw, vp):
    prog["mvp"].write((vp @ d.model).T.astype(np.float32).tobytes())
    if "model" in prog:
        prog["model"].write(np.asarray(d.model).T.astype(np.float32).tobytes())
    if "normal_matrix" in prog:
        prog["normal_matrix"].write(_normal_matrix(d.model).T.astype(np.float32).tobytes())
    for name in ("kd", "ks", "shininess"):
        if name in prog:
            prog[name].value = float(getattr(d, name))


class GLDrawing:
    """The GL objects of one view of an asset, to draw it (again) and read it back.

    ``render_gl`` is this once; the benchmark (:mod:`meshtool.bench.shading_gl`) times
    :meth:`draw` of the split and per-face variants. Parameters as :func:`render_gl`; use as
    a context manager or call :meth:`release`.
    """

    def __init__(self, asset: GLAsset, *, scene=None, camera=None, size=(512, 512),
                 variant: str = "split", force: bool | None = None, ctx=None):
        from ..scene import DEFAULT_SCENE
        from .camera import _basis, _bounding_sphere, fit_camera
        from .core import _parse_size

        if variant not in VARIANTS:
            raise BadParameterError(f"unknown GL variant {variant!r}; choose from "
                                    f"{', '.join(VARIANTS)}")
        w, h = self.size = _parse_size(size)
        if asset.n_faces == 0:
            raise BadParameterError("mesh has no faces to render", asset.path)
        self.asset = asset
        self.scene = scene = DEFAULT_SCENE if scene is None else scene
        if camera is None:
            camera = scene.cameras[0] if scene.cameras else fit_camera(asset.world_vertices,
                                                                       size=(w, h))
        self.camera = camera
        self.vp = view_projection(camera, (w, h), _bounding_sphere(asset.world_vertices))
        f, _, _ = _basis(camera)
        self._eye_view = (np.asarray(camera.position, np.float64), -f,
                          camera.projection == "orthographic")
        self.force = force
        self.variant = variant if force is None else ("exact" if force else "none")
        self.per_face = variant == "per-face" and force is None
        # forced (no flags) and per-face: one draw per group, as a renderer without a split
        self.draws = _per_face_draws(asset) if self.per_face or force is not None else \
            [(d, None) for d in asset.draws if len(d.triangles)]
        self._own = ctx is None
        self.ctx = create_context() if ctx is None else ctx
        self._made = []
        self._progs = {}
        try:
            self._guard(self._build)
        except BaseException:
            self.release()
            raise

    def _keep(self, obj):
        self._made.append(obj)
        return obj

    def _guard(self, fn, *args):
        try:
            return fn(*args)
        except MeshtoolError:
            raise
        except Exception as exc:  # noqa: BLE001 - moderngl raises plain Errors for GL failures
            raise ResourceError(f"OpenGL rendering failed ({type(exc).__name__}: {exc})",
                                self.asset.path) from None

    def _build(self):
        ctx, keep = self.ctx, self._keep
        w, h = self.size
        self.renderer = str(ctx.info.get("GL_RENDERER"))
        self.fbo = keep(ctx.framebuffer(
            color_attachments=[keep(ctx.renderbuffer((w, h), components=1, dtype="f4"))],
            depth_attachment=keep(ctx.depth_renderbuffer((w, h)))))
        self._vert = shader_source("mesh.vert")
        self._vbos = [keep(ctx.buffer(np.hstack([p, n]).astype(np.float32).tobytes()))
                      for p, n in self.asset.buffers]
        self._ibos = [keep(ctx.buffer(np.ascontiguousarray(d.triangles, np.uint32).tobytes()))
                      for d, _ in self.draws]
        self._ssbo = None
        tiered = self.asset.tier_methods is not None
        if self.per_face:
            codes = np.concatenate([c for _, c in self.draws])
            if tiered:                         # one byte per face: the method code
                data = codes.astype(np.uint8)
            else:                              # one bit per face: normalize
                data = np.packbits(codes == GL_METHOD_CODE["exact"], bitorder="little")
            data = np.concatenate([data, np.zeros(-len(data) % 4 + 4, np.uint8)])
            self._ssbo = keep(ctx.buffer(data.view("<u4").tobytes()))
        self._calls = []                       # (program, vao, per-call uniforms)
        base = 0
        for k, (d, _) in enumerate(self.draws):
            if self.per_face:
                prog = self._program(PER_FACE_TIER if tiered else PER_FACE)
            elif self.force is None and d.tier is not None:
                prog = self._program((TIER, d.tier))
            else:
                on = d.normalize if self.force is None else self.force
                prog = self._program(NORMALIZE if on else SKIP)
            self._calls.append((prog, self._vao(prog, k), d, base))
            base += len(d.triangles)

    def _program(self, key, frag=None):
        """The program of a mode (or of ``(TIER, method)``), made once."""
        if key not in self._progs:
            mode, tier = key if isinstance(key, tuple) else (key, None)
            prog = self._keep(self.ctx.program(
                vertex_shader=self._vert,
                fragment_shader=frag or shader_source("phong.frag", mode, tier)))
            if frag is None:
                _set_lights(prog, self.scene, self._eye_view)
            self._progs[key] = prog
        return self._progs[key]

    def _vao(self, prog, k):
        return self._keep(self.ctx.vertex_array(
            prog, [(self._vbos[self.draws[k][0].buffer], "3f 3f", "in_position", "in_normal")],
            index_buffer=self._ibos[k], index_element_size=4, skip_errors=True))

    def _state(self, fbo):
        import moderngl

        fbo.use()
        self.ctx.viewport = (0, 0) + tuple(self.size)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)   # both windings, as the software renderer

    def clear(self):
        """Clear colour (0) and depth (1), and set the depth test to ``<``."""
        self._state(self.fbo)
        self.ctx.depth_func = "<"
        self.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)

    def draw(self):
        """Issue the draw calls (split: one per draw, with its group's program; per-face:
        one per merged draw) into the current framebuffer; returns their number."""
        return self._guard(self._draw)

    def _draw(self):
        import moderngl

        if self._ssbo is not None:
            self._ssbo.bind_to_storage_buffer(0)
        for prog, vao, d, base in self._calls:
            if self.per_face:
                prog["face_base"].value = base
            _set_draw(prog, d, self.vp)
            vao.render(moderngl.TRIANGLES)
        return len(self._calls)

    def read(self):
        """(intensity (H, W) float32, covered (H, W) bool), row 0 at the top."""
        return self._guard(self._read)

    def _read(self):
        w, h = self.size
        self.ctx.finish()
        img = np.frombuffer(self.fbo.read(components=1, dtype="f4"), np.float32).reshape(h, w)
        dep = np.frombuffer(self.fbo.read(attachment=-1, components=1, dtype="f4"),
                            np.float32).reshape(h, w)
        return img[::-1].copy(), (dep < 1.0)[::-1].copy()

    def face_ids(self):
        """The same draws, in the same order, with ``face_id.frag`` into an R32I target: the
        winning triangle of each pixel in ``meshtool.load`` face order (-1: none)."""
        return self._guard(self._face_ids)

    def _face_ids(self):
        import moderngl

        w, h = self.size
        ctx, keep = self.ctx, self._keep
        fbo = keep(ctx.framebuffer(
            color_attachments=[keep(ctx.renderbuffer((w, h), components=1, dtype="i4"))],
            depth_attachment=keep(ctx.depth_renderbuffer((w, h)))))
        self._state(fbo)
        ctx.depth_func = "<"
        fbo.clear(depth=1.0)
        prog = self._program("face_id", shader_source("face_id.frag"))
        keyed = []
        for k, (d, _) in enumerate(self.draws):
            prog["draw_base"].value = self._calls[k][3]
            prog["mvp"].write((self.vp @ d.model).T.astype(np.float32).tobytes())
            self._vao(prog, k).render(moderngl.TRIANGLES)
            keyed.append(d.faces if d.faces is not None else np.full(len(d.triangles), -1))
        ctx.finish()
        raw = np.frombuffer(fbo.read(components=1, dtype="i4"), np.int32).reshape(h, w)
        dep = np.frombuffer(fbo.read(attachment=-1, components=1, dtype="f4"),
                            np.float32).reshape(h, w)
        key = np.concatenate(keyed).astype(np.int64)
        ids = np.where(dep < 1.0, key[np.clip(raw, 0, len(key) - 1)], -1)
        return ids[::-1].copy()

    def release(self):
        """Release every GL object made here (and the context when it was made here)."""
        for obj in reversed(self._made):
            obj.release()
        self._made = []
        if self._own and self.ctx is not None:
            self.ctx.release()
        self.ctx = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


def render_gl(asset: GLAsset, *, scene=None, camera=None, size=(512, 512),
              variant: str = "split", force: bool | None = None, face_ids: bool = False,
              ctx=None) -> GLImage:
    """Draw ``asset`` with OpenGL and read the intensities back.

    Parameters
    ----------
    asset : GLAsset (:func:`read_gl_asset`, :func:`asset_from_mesh`)
    scene : Scene, optional (lights, ambient; its first camera); DEFAULT_SCENE when None
    camera : Camera, optional
        Default: the scene's first camera, else the software renderer's camera fitted to
        ``asset.world_vertices`` (:func:`meshtool.render.camera.fit_camera`).
    size : (W, H)
    variant : "split" (two programs, one draw per group; with tier classes one program and
        one draw per class) or "per-face" (one program, one draw per group of draws, the flag
        per triangle from a bit buffer by gl_PrimitiveID; with tier classes the class's method
        code from a byte buffer)
    force : bool, optional
        True: every face with the normalizing program (the reference, "exact"); False: every
        face with the skipping one ("none"); one draw per group (as ``per-face``) instead of
        the split's two. None: the file's flags.
    face_ids : bool
        Also draw ``glsl/face_id.frag`` into an integer target: ``GLImage.face_id``, the
        winning triangle of each pixel in ``meshtool.load`` face order (-1: none).
    ctx : moderngl.Context, optional (default: :func:`create_context`, released after)

    Raises
    ------
    ResourceError
        No moderngl, no EGL context, or a GL failure.
    BadParameterError
        Bad size, unknown variant, too many or unsupported lights.
    """
    import time

    t0 = time.perf_counter()
    with GLDrawing(asset, scene=scene, camera=camera, size=size, variant=variant, force=force,
                   ctx=ctx) as g:
        g.clear()
        calls = g.draw()
        intensity, covered = g.read()
        ids = g.face_ids() if face_ids else None
        return GLImage(intensity=intensity, covered=covered, renderer=g.renderer,
                       variant=g.variant, draw_calls=calls, camera=g.camera, face_id=ids,
                       timings={"gl_s": time.perf_counter() - t0})


def agreement(gl_image: GLImage, intensity, face_id, *, tol: float) -> dict:
    """How a GL image agrees with the software renderer's (same camera and size).

    Parameters
    ----------
    gl_image : GLImage (with ``face_id`` when ``face_id`` is given)
    intensity : (H, W) float, the software renderer's (``RenderResult.intensity[m]``)
    face_id : (H, W) int, its face per pixel (``RenderResult.face_id``; -1 = empty)
    tol : float, the tolerance counted in ``frac_over_tol``

    Returns
    -------
    dict
        ``covered_cpu``, ``covered_gl``, ``coverage_mismatch`` (pixels covered by one only,
        as a fraction of the pixels the software renderer covers), ``same_face`` (fraction of
        pixels covered by both where both drew the same face; None without face ids), and
        over the pixels covered by both with the same face (all covered-by-both without ids):
        ``max_abs``, ``p999_abs`` (99.9th percentile), ``frac_over_tol``, ``n_compared``; and
        ``max_abs_any_face`` over every pixel covered by both.
    """
    cpu_cov = np.asarray(face_id) >= 0
    both = cpu_cov & gl_image.covered
    d = np.abs(np.asarray(intensity, np.float64) - gl_image.intensity)
    same = both if gl_image.face_id is None else both & (gl_image.face_id == face_id)
    n_cpu = max(int(cpu_cov.sum()), 1)
    ds = d[same]
    return {
        "covered_cpu": int(cpu_cov.sum()), "covered_gl": int(gl_image.covered.sum()),
        "coverage_mismatch": float(np.count_nonzero(cpu_cov ^ gl_image.covered) / n_cpu),
        "same_face": None if gl_image.face_id is None else
        float(same.sum() / max(int(both.sum()), 1)),
        "n_compared": int(same.sum()),
        "max_abs": float(ds.max()) if ds.size else 0.0,
        "p999_abs": float(np.quantile(ds, 0.999)) if ds.size else 0.0,
        "frac_over_tol": float(np.mean(ds > tol)) if ds.size else 0.0,
        "max_abs_any_face": float(d[both].max()) if both.any() else 0.0,
        "tol": float(tol),
    }
