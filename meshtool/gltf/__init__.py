"""THE glTF layer: nothing else in meshtool parses glTF.

================  ==========================================================================
``document``      :class:`Document` (JSON dict + resolved buffers), :func:`read_document`,
                  :func:`read_json`, :func:`read_record`
``container``     the GLB container: :func:`split_glb`, :func:`glb_bytes`
``accessors``     :data:`COMPONENT_DTYPES` (read and write), :func:`read_accessor` (byteStride,
                  sparse, normalized, quantized), :func:`primitive_triangles`,
                  :class:`BufferBuilder`
``nodes``         the default scene, world matrices, :func:`mesh_instances`
``extensions``    the one extension policy: :func:`check_required`
``materials``     material factors, split-layout clones, KHR_texture_transform
================  ==========================================================================
"""

from __future__ import annotations

from .accessors import (ARRAY_BUFFER, COMPONENT_DTYPES, ELEMENT_ARRAY_BUFFER, TRIANGLE_MODES,
                        BufferBuilder, primitive_triangles, read_accessor)
from .container import glb_bytes, split_glb
from .document import Document, read_document, read_json, read_record
from .extensions import DECODABLE_REQUIRED, check_required
from .nodes import NodeInstance, mesh_instances, world_matrices

__all__ = ["Document", "read_document", "read_json", "read_record", "split_glb", "glb_bytes",
           "COMPONENT_DTYPES", "read_accessor", "primitive_triangles", "BufferBuilder",
           "ARRAY_BUFFER", "ELEMENT_ARRAY_BUFFER", "TRIANGLE_MODES", "check_required",
           "DECODABLE_REQUIRED", "world_matrices", "mesh_instances", "NodeInstance"]
