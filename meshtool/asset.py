"""The asset record: everything a mesh file carries, in file order, for every reader and writer.

A reader (:mod:`meshtool.io`) fills one :class:`Asset`; a writer writes an Asset plus the
per-face arrays the bake gives it, and lists what its format cannot hold. A
:class:`~meshtool.mesh.Mesh` is the geometric view of an Asset after the normals policy.

Domains (where an attribute's rows live)
----------------------------------------
``vertex``  one row per vertex, ``values`` (V,) or (V, k)
``face``    one row per face *record* of the file (a polygon of PLY / OBJ / OFF, a triangle
            otherwise): ``values`` (R,) or (R, k), or a ragged list (``counts`` (R,) and
            ``values`` flat). Triangle ``t`` belongs to record ``face_polygon[t]``.
``corner``  one row per triangle corner: ``values`` (F, 3, k), corner order of ``faces``
            (PLY per-wedge lists such as MeshLab's ``texcoord``).

Every attribute keeps its stored dtype and the name(s) the file gave it, so that a writer of
the same format puts it back bit-exact.

The canonical face set of a glTF asset is **mesh space**: every triangle primitive of every
glTF mesh instanced by the default scene, once, in (mesh, primitive, triangle) order. The
instances (node -> mesh, world matrix) are listed in :attr:`Asset.instances`;
:func:`world_view` expands them for renderers and for glTF -> PLY.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .kernels.geometry import index_range

__all__ = ["Asset", "MeshCounts", "Attribute", "Material", "TextureRef", "Image", "Element", "Provenance",
           "FaceSource", "GltfPrimitive", "WorldView", "world_view", "frozen_array",
           "index_range"]


def frozen_array(a, dtype=None):
    """``a`` as a contiguous read-only array (None stays None)."""
    if a is None:
        return None
    a = np.ascontiguousarray(a, dtype=dtype)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Attribute:
    """One array of the file.

    Attributes
    ----------
    name : str
        The file's name for it: a PLY property (``red``, ``s``, ``quality``, ``texcoord``), a
        glTF semantic (``TEXCOORD_0``, ``COLOR_0``, ``TANGENT``, ``JOINTS_0``, ``_CUSTOM``),
        or the reader's name for OBJ / OFF data (``texcoord`` from ``vt``, ``color``,
        ``material``, ``group``, ``object``, ``smoothing``).
    domain : {"vertex", "face", "corner"}
        See the module docstring.
    values : ndarray
        In the stored dtype (glTF: as decoded, see ``note``).
    kind : str
        What it means: ``uv``, ``color``, ``tangent``, ``joints``, ``weights``, ``label``
        (ids into ``labels``), ``material`` (ids into ``Asset.materials``), ``scalar``, ``list``.
    normalized : bool
        Integer values that stand for ``value / max`` (glTF normalized integers).
    counts : (R,) int64 or None
        Ragged list property: the length of each record's list; ``values`` is then flat.
    count_dtype : str or None
        PLY list properties: the numpy code of the length type (``u1``); None for scalars.
    labels : tuple of str or None
        ``kind == "label"``: the name of each id (OBJ group and object names).
    note : str
        How the values were decoded or filled, when not exactly as stored.
    """

    name: str
    domain: str
    values: np.ndarray
    kind: str = "scalar"
    normalized: bool = False
    counts: np.ndarray | None = None
    count_dtype: str | None = None
    labels: tuple | None = None
    note: str = ""

    @property
    def width(self) -> int:
        """Components per row (per corner for the corner domain; 1 for ragged lists)."""
        v = self.values
        if self.counts is not None:
            return 1
        return 1 if v.ndim == 1 else int(v.shape[-1]) if self.domain != "corner" or \
            v.ndim == 3 else 1

    def is_list(self) -> bool:
        """A PLY list property (fixed or ragged)."""
        return self.count_dtype is not None


@dataclass(frozen=True)
class TextureRef:
    """A material's reference to an image: ``image`` indexes :attr:`Asset.images`, ``texcoord``
    the UV set; ``transform`` the (3, 3) UV matrix (rows) of KHR_texture_transform or None."""

    image: int
    texcoord: int = 0
    transform: tuple | None = None


@dataclass(frozen=True)
class Material:
    """A neutral PBR-ish material record (OBJ ``mtl``, glTF materials, PLY ``TextureFile``).

    Attributes
    ----------
    name : str
    base_color : (4,) tuple of float
        Linear RGBA (OBJ ``Kd`` and ``d``; glTF ``baseColorFactor``).
    metallic, roughness : float
        OBJ: 0 and ``1 - sqrt(Ns / 1000)`` clipped to [0, 1] (a Phong exponent as a roughness);
        glTF: the factors.
    emissive : (3,) tuple of float
    textures : dict[str, TextureRef]
        By slot: ``base_color`` (``map_Kd``), ``normal`` (``bump`` / ``norm``), ``emissive``
        (``map_Ke``), ``metallic_roughness``, ``occlusion``, ``specular`` (``map_Ks``),
        ``alpha`` (``map_d``).
    source : dict
        The material as the file states it (OBJ: statement -> values; glTF: the JSON), for
        writers of the same format.
    """

    name: str
    base_color: tuple = (0.8, 0.8, 0.8, 1.0)
    metallic: float = 0.0
    roughness: float = 1.0
    emissive: tuple = (0.0, 0.0, 0.0)
    textures: dict = field(default_factory=dict)
    source: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Image:
    """An image a material refers to.

    Attributes
    ----------
    name : str
        The reference as written (glTF uri or name, ``map_Kd`` argument, ``TextureFile``).
    path : pathlib.Path or None
        The file, resolved inside the asset root (it may be missing; None when embedded).
    data : bytes or None
        Embedded bytes (GLB bufferView, data URI).
    mime : str or None
    """

    name: str
    path: object = None
    data: bytes | None = None
    mime: str | None = None

    def read(self) -> bytes | None:
        """The image's bytes (None when its file is missing)."""
        if self.data is not None:
            return self.data
        if self.path is not None and self.path.is_file():
            return self.path.read_bytes()
        return None


@dataclass(frozen=True, eq=False)
class Element:
    """A PLY element other than ``vertex`` and ``face``, kept bit-exact.

    Attributes
    ----------
    name : str
    count : int
    properties : tuple of (name, dtype code, count dtype code or None)
    data : dict[str, ndarray or (counts, flat)]
    after : str
        The element it followed in the file (``"vertex"``, ``"face"``, another name, or
        ``""`` when it came first).
    """

    name: str
    count: int
    properties: tuple
    data: dict
    after: str = ""


@dataclass(frozen=True, eq=False)
class FaceSource:
    """Where each canonical face of a glTF asset came from.

    Attributes
    ----------
    face_node : (F,) int32
        The first node of the default scene that instances the face's mesh.
    face_mesh, face_primitive : (F,) int32
        glTF mesh and primitive indices.
    face_local : (F,) int64
        Index of the face inside its primitive, after strips and fans became lists.
    face_material : (F,) int32
        glTF material of the face's primitive (-1 when it has none).
    node_similarity : dict[int, bool]
        Per node of the default scene: its world transform is a rotation times a uniform scale.
    materials : tuple of dict
        Per glTF material: ``{"name", "metallic", "roughness", "base_color"}``.
    mesh_names : tuple of str
        Per glTF mesh, its name ("" when unnamed).
    """

    face_node: np.ndarray
    face_mesh: np.ndarray
    face_primitive: np.ndarray
    face_local: np.ndarray
    face_material: np.ndarray | None = None
    node_similarity: dict = field(default_factory=dict)
    materials: tuple = ()
    mesh_names: tuple = ()

    def __post_init__(self):
        if self.face_material is None:
            object.__setattr__(self, "face_material", np.full(len(self.face_mesh), -1))
        for name, dt in (("face_node", np.int32), ("face_mesh", np.int32),
                         ("face_primitive", np.int32), ("face_local", np.int64),
                         ("face_material", np.int32)):
            object.__setattr__(self, name, frozen_array(getattr(self, name), dt))


@dataclass(frozen=True, eq=False)
class GltfPrimitive:
    """One triangle primitive of the canonical face set of a glTF asset.

    Attributes
    ----------
    mesh, primitive : int
        glTF indices.
    face_start, face_count : int
        Its canonical faces: rows ``face_start .. face_start + face_count`` of ``Asset.faces``.
    vertex_start, vertex_count : int
        Its vertex block: rows of ``Asset.vertices`` (primitives with the same attribute
        accessors share one block).
    attributes : dict[str, int]
        Semantic -> accessor index, as in the file.
    targets : tuple of (position delta (n, 3) float64 or None, normal delta or None)
        Morph targets (applied with the node's weights in :func:`world_view` only).
    """

    mesh: int
    primitive: int
    face_start: int
    face_count: int
    vertex_start: int
    vertex_count: int
    attributes: dict
    targets: tuple = ()


@dataclass(frozen=True, eq=False)
class Provenance:
    """Where an asset came from.

    Attributes
    ----------
    path : str
    format : {"ply", "obj", "stl", "off", "gltf", "glb"}
    encoding : str or None
        PLY/OFF: ``ascii`` / ``binary_little_endian`` / ...; STL: ``ascii`` / ``binary``.
    resources : tuple of str
        Other files read (buffers, ``mtllib``), resolved inside the asset root.
    document : meshtool.gltf.Document or None
        glTF: the document (JSON + buffers) a glTF writer edits; None otherwise.
    info : dict
        Per-format details a writer of the same format needs (PLY: ``face_list`` = the count
        and index types of ``vertex_indices``, ``face_list_name``).
    """

    path: str
    format: str
    encoding: str | None = None
    resources: tuple = ()
    document: object = None
    info: dict = field(default_factory=dict)


class MeshCounts:
    """``n_faces`` and ``n_vertices`` of a record with ``faces`` (F, 3) and ``vertices``."""

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])


@dataclass(frozen=True, eq=False)
class Asset(MeshCounts):
    """Everything a mesh file carries, in file order.

    Attributes
    ----------
    vertices : (V, 3) float64
        Positions (glTF: mesh space). ``position_dtype`` is the stored type.
    faces : (F, 3) int64
        Triangles in file order (polygons triangulated in place; glTF strips and fans as lists).
    normals : (V, 3) float64 or None
        Authored vertex normals as stored, decoded (dequantized), not made unit (zeros and
        NaN kept); None when the file has none.
    position_dtype : numpy dtype
        float32 or float64 (text formats: float64).
    attributes : tuple of Attribute
        Vertex, face and corner attributes in file order.
    materials : tuple of Material
    images : tuple of Image
    comments : tuple of (keyword, text)
        PLY ``comment`` / ``obj_info`` lines, OBJ / OFF ``#`` comments, in order.
    elements : tuple of Element
        PLY elements other than vertex and face.
    face_records : int
        Face records of the file (polygons), R; ``F`` when every record is a triangle.
    instances : tuple of meshtool.gltf.NodeInstance
        glTF: the default scene's mesh instances.
    face_source : FaceSource or None
        glTF: mesh, primitive, local index and material of every canonical face.
    primitives : tuple of GltfPrimitive
        glTF: the canonical primitives in order.
    vertex_file_index : (V,) int64 or None
        The file's position record each vertex came from where the reader split or welded
        vertices (OBJ corners with different ``vt``/``vn``; STL welded corners).
    provenance : Provenance
    warnings : tuple of str
        What was wrong with the input and how it was handled (counted).
    dropped : tuple of str
        References the reader left out (``--skip-outside-resources``) and data it could not
        keep, one line each.
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None
    provenance: Provenance
    position_dtype: object = np.dtype(np.float64)
    attributes: tuple = ()
    materials: tuple = ()
    images: tuple = ()
    comments: tuple = ()
    elements: tuple = ()
    face_records: int | None = None
    instances: tuple = ()
    face_source: FaceSource | None = None
    primitives: tuple = ()
    vertex_file_index: np.ndarray | None = None
    warnings: tuple = ()
    dropped: tuple = ()
    _face_polygon: np.ndarray | None = None

    def __post_init__(self):
        object.__setattr__(self, "attributes", tuple(self.attributes))
        object.__setattr__(self, "warnings", tuple(self.warnings))
        object.__setattr__(self, "dropped", tuple(self.dropped))
        object.__setattr__(self, "position_dtype", np.dtype(self.position_dtype))
        if self.face_records is None:
            n = len(self.faces) if self._face_polygon is None else \
                (int(self._face_polygon[-1]) + 1 if len(self._face_polygon) else 0)
            object.__setattr__(self, "face_records", n)

    # --- provenance shortcuts (what compute_normals and the writers read)
    @property
    def path(self) -> str:
        return self.provenance.path

    @property
    def format(self) -> str:
        return self.provenance.format

    @property
    def face_polygon(self) -> np.ndarray | None:
        """(F,) int64 record of each triangle (``arange(F)`` when every record is a triangle);
        None for STL and glTF (one record per triangle, see ``face_source``)."""
        if self._face_polygon is not None:
            return self._face_polygon
        if self.format in ("stl", "gltf", "glb"):
            return None
        return np.arange(self.n_faces, dtype=np.int64)

    def triangles_are_records(self) -> bool:
        """Every face record is one triangle (no gather needed from records to triangles)."""
        return self._face_polygon is None

    # --- attributes
    def attribute(self, name: str, domain: str | None = None) -> Attribute | None:
        """The first attribute called ``name`` (in ``domain`` when given), or None."""
        for a in self.attributes:
            if a.name == name and (domain is None or a.domain == domain):
                return a
        return None

    def by_domain(self, domain: str) -> tuple:
        """The attributes of one domain, in file order."""
        return tuple(a for a in self.attributes if a.domain == domain)

    @property
    def vertex_attributes(self) -> dict:
        """Vertex attributes by name (the form :class:`~meshtool.mesh.Mesh` keeps)."""
        return {a.name: a.values for a in self.attributes if a.domain == "vertex"}

    def replace(self, **changes) -> "Asset":
        """A copy with some fields replaced."""
        return replace(self, **changes)


@dataclass(frozen=True, eq=False)
class WorldView:
    """An asset with its instances expanded (glTF scenes; the asset itself otherwise).

    Attributes
    ----------
    vertices : (Vw, 3) float64
        World positions (morph targets applied with each node's default weights).
    faces : (Fw, 3) int64
        Each instance's faces, instances in :attr:`Asset.instances` order; corners 1 and 2
        swapped under a mirroring transform.
    normals : (Vw, 3) float64 or None
        The file's normals by the inverse transpose, each with the length it has in the file.
    face_canonical : (Fw,) int64
        The canonical (mesh-space) face each world face copies.
    vertex_canonical : (Vw,) int64
        The canonical vertex each world vertex copies.
    face_instance : (Fw,) int32
        Index into :attr:`Asset.instances` (-1 for a non-glTF asset).
    vertex_instance : (Vw,) int32
        Index into :attr:`Asset.instances` of each world vertex (-1 for a non-glTF asset).
    face_mirrored : (Fw,) bool or None
        Corners 1 and 2 were swapped (None when no instance mirrors).
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None
    face_canonical: np.ndarray
    vertex_canonical: np.ndarray
    face_instance: np.ndarray
    vertex_instance: np.ndarray
    face_mirrored: np.ndarray | None = None

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])


def world_normals(nrm, file_length, normal_matrix):
    """Mesh-space normals to world space, keeping the length the file gave them.

    Parameters
    ----------
    nrm : (N, 3) float64
        Normals in mesh space (dequantized, morph targets applied).
    file_length : (N,) float64
        Length of each normal as stored (mesh space, dequantized, before morphing): what
        :func:`meshtool.normals.compute_normals` checks, so that a node's scale (``inv(M3).T``
        scales normals by 1/s) is not taken for a bad normal.
    normal_matrix : (3, 3) float64 or None
        ``inv(M3).T``; None when M3 is singular (normals NaN).

    Returns
    -------
    (N, 3) float64
        Direction ``normal_matrix @ n``, length ``file_length``; zero normals stay zero, NaN
        ones NaN.
    """
    if normal_matrix is None:
        return np.full_like(nrm, np.nan)
    top = float(np.max(np.abs(normal_matrix)))
    with np.errstate(all="ignore"):
        w = nrm @ (normal_matrix / top).T if np.isfinite(top) and top > 0 else \
            np.full_like(nrm, np.nan)
        length = np.sqrt(np.einsum("ij,ij->i", w, w))
        ok = np.isfinite(length) & (length > 0)
        scale = np.divide(file_length, length, out=np.ones_like(length), where=ok)
        return w * scale[:, None]


def world_view(asset: Asset, *, morph: bool = True) -> WorldView:
    """Expand a glTF asset's instances into world space (identity for other formats).

    Each instance of the default scene adds a copy of its mesh's canonical primitives:
    positions by the node's world matrix M (after morph targets with the node's weights,
    unless ``morph`` is False: the base pose, which the bake's flags are for),
    normals by ``inv(M3).T`` with the length they have in the file, and corners 1 and 2 of
    each triangle swapped where det M3 < 0 so that front faces stay counter-clockwise.
    """
    n_f, n_v = asset.n_faces, asset.n_vertices
    if not asset.instances:
        return WorldView(vertices=asset.vertices, faces=asset.faces, normals=asset.normals,
                         face_canonical=np.arange(n_f, dtype=np.int64),
                         vertex_canonical=np.arange(n_v, dtype=np.int64),
                         face_instance=np.full(n_f, -1, dtype=np.int32),
                         vertex_instance=np.full(n_v, -1, dtype=np.int32))
    verts, norms, faces, f_canon, v_canon, f_inst, f_mirror = [], [], [], [], [], [], []
    v_inst = []
    by_mesh: dict = {}
    for prim in asset.primitives:
        by_mesh.setdefault(prim.mesh, []).append(prim)
    base_len = None
    if asset.normals is not None:
        with np.errstate(all="ignore"):
            base_len = np.sqrt(np.einsum("ij,ij->i", asset.normals, asset.normals))
    n_out = 0
    any_mirror = False
    for k, inst in enumerate(asset.instances):
        m = np.asarray(inst.matrix, dtype=np.float64)
        m3 = m[:3, :3]
        try:
            inv = np.linalg.inv(m3)
            nmat = inv.T if np.isfinite(inv).all() else None
        except np.linalg.LinAlgError:
            nmat = None
        emitted: dict = {}
        for prim in by_mesh.get(inst.mesh, ()):
            weights = inst.weights if morph and prim.targets and inst.weights and \
                any(inst.weights) else None
            key = (prim.vertex_start, id(prim) if weights else None)
            vs, vc = prim.vertex_start, prim.vertex_count
            if key not in emitted:
                pos = asset.vertices[vs:vs + vc]
                nrm = None if asset.normals is None else asset.normals[vs:vs + vc]
                if weights:
                    pos = pos.copy()
                    nrm = None if nrm is None else nrm.copy()
                    for w, (dp, dn) in zip(weights, prim.targets):
                        if w and dp is not None:
                            pos += float(w) * dp
                        if w and dn is not None and nrm is not None:
                            nrm += float(w) * dn
                with np.errstate(all="ignore"):
                    verts.append(pos @ m3.T + m[:3, 3])
                if nrm is not None:
                    norms.append(world_normals(nrm, base_len[vs:vs + vc], nmat))
                v_canon.append(np.arange(vs, vs + vc, dtype=np.int64))
                v_inst.append(np.full(vc, k, dtype=np.int32))
                emitted[key] = n_out
                n_out += vc
            t = asset.faces[prim.face_start:prim.face_start + prim.face_count] - vs + emitted[key]
            if inst.mirrored:
                t = t[:, [0, 2, 1]]
                any_mirror = True
            faces.append(t)
            f_canon.append(np.arange(prim.face_start, prim.face_start + prim.face_count,
                                     dtype=np.int64))
            f_inst.append(np.full(prim.face_count, k, dtype=np.int32))
            f_mirror.append(np.full(prim.face_count, bool(inst.mirrored)))

    def cat(parts, shape, dtype):
        return np.concatenate(parts) if parts else np.zeros(shape, dtype=dtype)

    return WorldView(vertices=cat(verts, (0, 3), np.float64), faces=cat(faces, (0, 3), np.int64),
                     normals=cat(norms, (0, 3), np.float64) if asset.normals is not None
                     else None,
                     face_canonical=cat(f_canon, (0,), np.int64),
                     vertex_canonical=cat(v_canon, (0,), np.int64),
                     face_instance=cat(f_inst, (0,), np.int32),
                     vertex_instance=cat(v_inst, (0,), np.int32),
                     face_mirrored=cat(f_mirror, (0,), bool) if any_mirror else None)
