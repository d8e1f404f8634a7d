"""Read back what :func:`~morph.export.write_glb` wrote, as numpy arrays in morph's world frame.

pygltflib parses the JSON but returns accessors as raw bytes; this decodes the few accessor
layouts morph writes (tightly packed, no sparse storage) so tests and tools can check skins,
joints and morph targets without a 3D package.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pygltflib as gl

from ..errors import InputFileError
from ..frames import gltf_to_morph

__all__ = ["accessor_array", "read_glb", "GlbPrimitive", "GlbContents"]

_DTYPES = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def accessor_array(gltf: gl.GLTF2, index: int) -> np.ndarray:
    """Accessor ``index`` of a loaded GLB as an array [count, width] (SCALAR: [count])."""
    accessor = gltf.accessors[index]
    view = gltf.bufferViews[accessor.bufferView]
    dtype = np.dtype(_DTYPES[accessor.componentType])
    width = _WIDTHS[accessor.type]
    if view.byteStride not in (None, 0, dtype.itemsize * width):
        raise InputFileError(f"accessor {index} is interleaved (byteStride {view.byteStride}); not a morph GLB")
    start = (view.byteOffset or 0) + (accessor.byteOffset or 0)
    data = np.frombuffer(gltf.binary_blob(), dtype=dtype, count=accessor.count * width, offset=start)
    return data.reshape(accessor.count, width) if width > 1 else data.copy()


@dataclass
class GlbPrimitive:
    """One primitive: positions_world [n, 3] (morph frame), uvs [n, 2] (glTF, v down),
    triangles [f, 3], joints/weights [n, 4S] (all sets concatenated), targets [E, n, 3] (morph frame),
    material name and its base-colour image bytes (PNG) or None."""

    positions_world: np.ndarray
    uvs: np.ndarray
    triangles: np.ndarray
    joints: np.ndarray | None
    weights: np.ndarray | None
    targets: np.ndarray | None
    material: str
    base_color_png: bytes | None


@dataclass
class GlbContents:
    primitives: list[GlbPrimitive]
    joint_names: list[str] = field(default_factory=list)
    joints_world: np.ndarray | None = None  # [J, 3] morph frame, from the node hierarchy
    inverse_bind_matrices: np.ndarray | None = None  # [J, 4, 4] glTF frame, row-major
    target_names: list[str] = field(default_factory=list)


def _image_bytes(gltf: gl.GLTF2, material: gl.Material) -> bytes | None:
    info = material.pbrMetallicRoughness.baseColorTexture if material.pbrMetallicRoughness else None
    if info is None:
        return None
    view = gltf.bufferViews[gltf.images[gltf.textures[info.index].source].bufferView]
    start = view.byteOffset or 0
    return gltf.binary_blob()[start:start + view.byteLength]


def _sets(gltf: gl.GLTF2, attributes, prefix: str) -> np.ndarray | None:
    arrays, s = [], 0
    while getattr(attributes, f"{prefix}_{s}", None) is not None:
        arrays.append(accessor_array(gltf, getattr(attributes, f"{prefix}_{s}")))
        s += 1
    return np.concatenate(arrays, axis=1) if arrays else None


def _joint_positions(gltf: gl.GLTF2, skin: gl.Skin) -> np.ndarray:
    parent = {child: index for index, node in enumerate(gltf.nodes) for child in (node.children or [])}

    def world(index: int) -> np.ndarray:
        offset = np.asarray(gltf.nodes[index].translation or [0.0, 0.0, 0.0], dtype=np.float64)
        return offset + (world(parent[index]) if index in parent else 0.0)

    return gltf_to_morph(np.stack([world(j) for j in skin.joints]))


def read_glb(path: str | Path) -> GlbContents:
    """Decode the first mesh (and its skin) of a GLB written by morph."""
    gltf = gl.GLTF2.load_binary(str(path))
    if not gltf.meshes:
        raise InputFileError(f"{path} has no mesh")
    mesh = gltf.meshes[0]
    primitives = []
    for primitive in mesh.primitives:
        attributes = primitive.attributes
        # pygltflib loads morph targets as plain dicts, attributes as objects
        targets = [gltf_to_morph(accessor_array(gltf, t["POSITION"] if isinstance(t, dict) else t.POSITION))
                   for t in (primitive.targets or [])]
        material = gltf.materials[primitive.material]
        primitives.append(GlbPrimitive(
            positions_world=gltf_to_morph(accessor_array(gltf, attributes.POSITION)),
            uvs=accessor_array(gltf, attributes.TEXCOORD_0).astype(np.float64),
            triangles=accessor_array(gltf, primitive.indices).reshape(-1, 3).astype(np.int64),
            joints=_sets(gltf, attributes, "JOINTS"), weights=_sets(gltf, attributes, "WEIGHTS"),
            targets=np.stack(targets) if targets else None, material=material.name,
            base_color_png=_image_bytes(gltf, material)))
    contents = GlbContents(primitives=primitives, target_names=list((mesh.extras or {}).get("targetNames", [])))
    skinned = [node.skin for node in gltf.nodes if node.mesh == 0 and node.skin is not None]
    if skinned:
        skin = gltf.skins[skinned[0]]
        contents.joint_names = [gltf.nodes[j].name for j in skin.joints]
        contents.joints_world = _joint_positions(gltf, skin)
        matrices = accessor_array(gltf, skin.inverseBindMatrices).reshape(-1, 4, 4)
        contents.inverse_bind_matrices = matrices.transpose(0, 2, 1).astype(np.float64)
    return contents
