"""glTF outputs: :mod:`meshtool.io.gltf_edit` (a glTF input's document edited) and
:mod:`meshtool.io.gltf_build` (a document built for any other asset). This module keeps the
record reader under its earlier name for callers that still import it from here."""

from __future__ import annotations

from ..gltf.document import read_record as read_gltf_record

__all__ = ["read_gltf_record"]
