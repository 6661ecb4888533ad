"""verify's specular check: skip faces under a possible highlight whose specular error
exceeds the scene's budget, re-tested on the file's geometry as stored.

    n = specular_unsafe(parts, scene, path)       # (F_skip_unsafe,) per part, summed by the caller

The bake decides with a scene (``bake --scene``) through :func:`meshtool.bake.decide_flags`
(:func:`meshtool.guard.decide_normalize`: the highlight test per camera and light, then the
specular error ``1 - (1 - bound)^n`` against ``specular_budget``). Verify calls the same
function on each part's stored positions and normals, with the diffuse part switched off
(criterion ``bound``, threshold 1): a face it then normalizes has a possible highlight and
too large a specular error (or is undefined). Among the file's skip faces that pass verify's
diffuse check, those are ``unsafe_specular``. The geometry is taken in the file's own
coordinates (PLY, USD points, glTF mesh space); every face takes the scene's material rule
for a mesh of the file's name (its default material unless one is named like the file).
"""

from __future__ import annotations

import numpy as np

from .parts import face_owner, part_mesh

__all__ = ["specular_unsafe_faces", "scene_for"]


def scene_for(scene, record) -> tuple:
    """``(Scene or None, warnings)``: the scene to check with (``scene``: a Scene, a scene
    file or a dict; None: none) and what the bake record says about it (a bake made with a
    scene that is not given, or with another scene)."""
    from ..scene import as_scene
    recorded = ((record or {}).get("parameters") or {}).get("scene")
    sc = as_scene(scene) if scene is not None else None
    warnings = []
    if sc is None and recorded:
        warnings.append(f"baked with a scene (hash {recorded}): give --scene to check the "
                        "specular guard too")
    elif sc is not None and recorded and recorded != sc.source_hash:
        warnings.append(f"the scene given (hash {sc.source_hash}) is not the bake's "
                        f"(hash {recorded})")
    return sc, tuple(warnings)


def specular_unsafe_faces(part, scene, path: str | None = None) -> np.ndarray:
    """(F,) bool per face of ``part``: a highlight is possible on it and its specular error
    exceeds the scene's budget (or it is undefined), by the bake's own decision."""
    from ..bake import decide_flags
    from ..bake.stored import criteria_from_stored
    mesh, vn32, cn32 = part_mesh(part, path)
    crit = criteria_from_stored(mesh.faces, vn32, cn32, criterion="bound")
    d = decide_flags(mesh, crit, criterion="bound", threshold=1.0, scene=scene, vn32=vn32,
                     cn32=cn32)
    out = np.zeros(part.n_faces, dtype=bool)
    np.logical_or.at(out, face_owner(part), np.asarray(d.normalize, dtype=bool))
    return out
