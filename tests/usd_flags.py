"""How a pipeline finds the skip faces of meshtool's USD output with usd-core alone.

docs/integration.md quotes the region between "doc:begin" and "doc:end" verbatim
(tests/test_integration_readers.py keeps the two equal); tests/test_usd_export.py runs it on
every output. Import it only where usd-core is installed.
"""

# doc:begin usd-core-skip-faces
from pxr import Usd, UsdGeom


def skip_faces(mesh: UsdGeom.Mesh) -> list[int]:
    """Face indices of a mesh in meshtool's USD output that may skip renormalization.

    The GeomSubset family "meshtool:normalize" (a partition) has the subsets "normalize" and
    "skip"; the uniform int primvar "meshtool:normalize" holds the same flag per face (1 =
    renormalize), for readers that drop subsets. Face k is the k-th of faceVertexCounts.
    """
    for subset in UsdGeom.Subset.GetGeomSubsets(mesh, "face", "meshtool:normalize"):
        if subset.GetPrim().GetName() == "skip":
            return list(subset.GetIndicesAttr().Get())
    flags = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("meshtool:normalize")
    if flags and flags.HasAuthoredValue():
        return [k for k, v in enumerate(flags.ComputeFlattened()) if v == 0]
    return []             # not baked: renormalize everywhere


def skip_faces_of_file(path) -> dict[str, list[int]]:
    """Per mesh prim path, its skip faces (instance proxies included)."""
    stage = Usd.Stage.Open(str(path))
    return {str(prim.GetPath()): skip_faces(UsdGeom.Mesh(prim))
            for prim in stage.Traverse(Usd.TraverseInstanceProxies())
            if prim.IsA(UsdGeom.Mesh)}
# doc:end
