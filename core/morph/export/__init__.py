"""Export of one shape of a prior: OBJ + MTL (quads, UDIM), GLB (skin, morph targets), USD
(quads, UDIM subsets, UsdSkel, blend shapes), PNG textures.

The exporters take the shape as ``verts_world [N, 3]`` in morph's world frame (z-up, metres,
front −y) together with the prior's :class:`~morph.types.MeshTopology`, and write atomically.
"""

from .glb import write_glb
from .gltf_read import GlbContents, GlbPrimitive, accessor_array, read_glb
from .images import encode_png, orm_filename, read_png, texture_filename, to_uint8_rgb, write_png
from .shape_keys import component_shape_keys
from .skin import skin_influence_sets
from ..obj import ObjMesh, read_obj
from .obj import write_obj
from .usd import write_usd
from .usd_check import UsdContents, read_usd, validate_usd
from ..frames import gltf_to_morph, morph_to_gltf
from .udim import polygon_tiles, used_tiles
from .validate import error_messages, validate_gltf, validator_unavailable_reason

__all__ = ["write_obj", "read_obj", "ObjMesh", "write_glb", "skin_influence_sets", "read_glb", "GlbContents",
           "GlbPrimitive", "accessor_array", "write_png", "read_png",
           "encode_png", "to_uint8_rgb", "texture_filename", "orm_filename", "polygon_tiles", "used_tiles", "morph_to_gltf", "gltf_to_morph",
           "validate_gltf", "error_messages", "validator_unavailable_reason", "write_usd", "read_usd", "validate_usd",
           "UsdContents", "component_shape_keys"]
