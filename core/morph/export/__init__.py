"""Export of one shape of a prior: OBJ + MTL (quads, UDIM), GLB (skin, morph targets), USD
(quads, UDIM subsets, UsdSkel, blend shapes), PNG textures.

The exporters take the shape as ``verts_world [N, 3]`` in morph's world frame (z-up, metres,
front −y) together with the prior's :class:`~morph.types.MeshTopology`, and write atomically.
Reading files back (OBJ, GLB, USD meshes) and the format-level OBJ writer live in :mod:`morph.io`.
"""

from .glb import write_glb
from .images import encode_png, orm_filename, read_png, texture_filename, to_uint8_rgb, write_png
from .shape_keys import component_shape_keys
from .skin import skin_influence_sets
from .obj import write_obj
from .parts import MeshPart, mesh_parts, part_topology
from .usd import write_usd
from .usd_check import UsdContents, read_usd, read_usd_meshes, validate_usd
from ..frames import gltf_to_morph, morph_to_gltf
from .udim import polygon_tiles, used_tiles
from .validate import error_messages, validate_gltf, validator_unavailable_reason

__all__ = ["write_obj", "write_glb", "skin_influence_sets", "write_png", "read_png",
           "encode_png", "to_uint8_rgb", "texture_filename", "orm_filename", "polygon_tiles", "used_tiles", "morph_to_gltf", "gltf_to_morph",
           "validate_gltf", "error_messages", "validator_unavailable_reason", "write_usd", "read_usd", "read_usd_meshes",
           "validate_usd", "UsdContents", "component_shape_keys", "MeshPart", "mesh_parts", "part_topology"]
