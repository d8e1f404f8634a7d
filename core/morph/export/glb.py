"""Binary glTF 2.0 (GLB) export: triangulated, one primitive per UDIM tile, skinned, with morph targets.

What a game engine or Blender gets:

* **Axes.** glTF is y-up with the front facing +z. Positions, normals, joints and morph-target
  deltas are rotated from morph's world (z-up, front −y): glTF (x, y, z) = morph (x, z, −y), i.e.
  glTF +y = morph +z and glTF +z = morph −y, so the prior's front (−y) faces glTF's front (+z).
  Units stay metres.
* **Tiles.** glTF has no UDIM, so each tile becomes a primitive with UVs shifted into [0, 1]
  (glTF's v axis points down the image: v_gltf = 1 − (v − v0)) and its own PBR
  metallic-roughness material whose base colour is that tile's baked albedo and whose ORM
  texture (``orm=``: occlusion R, roughness G, metalness B, linear) is read by both
  ``occlusionTexture`` and ``metallicRoughnessTexture``, as glTF allows.
* **Seams.** Vertices are split wherever a vertex has several UVs (keys (vertex, uv)); normals
  are computed on the unsplit mesh first, so seams do not show in the shading.
* **Skin.** One node per joint at the position this shape's skeleton gives (translation
  relative to its parent, identity rotation) and inverse bind matrices for that rest pose.
  Every influence is kept: glTF allows several JOINTS_n/WEIGHTS_n sets, so I influences become
  ⌈I/4⌉ sets, largest weights first (a loader that reads only set 0 gets the four strongest),
  unused slots weight 0 with joint 0, rows summing to 1 in float32. Duplicate joints of one
  vertex are merged.
* **Morph targets.** Expression shapes become POSITION-delta targets on every primitive, with
  names in ``mesh.extras.targetNames`` (the convention Blender and three.js read) and default
  weights 0; optional shape keys (``pc1``…, :mod:`.shape_keys`) follow them as more targets.
* **Parts.** A topology whose ``tile_names`` names parts (:mod:`.parts`: a dressed body) is
  written as one mesh and one node per part, each named after its part, every node bound to the
  one skin (one joint hierarchy); each part has its own primitive and material per tile (named
  after the part, ``<part>_<tile>`` when it spans several tiles; images ``albedo.<material>``),
  and every part's mesh carries every morph target under the same names, so one weight (and
  the animation's ``weights`` channel, one per mesh node) drives them all. Without
  ``tile_names`` the file is one mesh named ``name``, as before.
* **Animation.** ``animation=`` a :class:`~morph.animation.clip.Clip` adds one glTF animation
  (rotation channels on the joints, translation on the roots, ``weights`` on the mesh node;
  :mod:`.glb_animation`); without it the file holds the rest pose only, as before.

Built with pygltflib; the binary buffer is assembled here (pygltflib has no array helpers).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pygltflib as gl

from ..atomic import atomic_path
from ..errors import ExportError, InvalidMeshError, TopologyMismatchError
from ..types import DEFAULT_ROUGHNESS, MeshTopology
from .glb_animation import add_animation
from .images import encode_png
from .skin import skin_influence_sets
from ..arrays import as_numpy
from ..frames import morph_to_gltf
from .parts import mesh_parts, part_material_names
from .udim import polygon_tiles, tile_origin

__all__ = ["write_glb"]

_FLOAT, _UBYTE, _USHORT, _UINT = 5126, 5121, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_ROUGHNESS = DEFAULT_ROUGHNESS  # without an ORM texture: MPFB2's skin roughness, a dielectric


class _Buffer:
    """The GLB binary chunk: bufferViews appended 4-byte aligned, accessors over them."""

    def __init__(self, gltf: gl.GLTF2) -> None:
        self.gltf, self.chunks, self.length = gltf, [], 0

    def view(self, data: bytes, target: int | None = None) -> int:
        padding = (-self.length) % 4
        if padding:
            self.chunks.append(b"\x00" * padding)
            self.length += padding
        self.gltf.bufferViews.append(gl.BufferView(buffer=0, byteOffset=self.length,
                                                   byteLength=len(data), target=target))
        self.chunks.append(data)
        self.length += len(data)
        return len(self.gltf.bufferViews) - 1

    def accessor(self, array: np.ndarray, kind: str, component: int, target: int | None = _ARRAY_BUFFER,
                 bounds: bool = False) -> int:
        dtype = {_FLOAT: np.float32, _UBYTE: np.uint8, _USHORT: np.uint16, _UINT: np.uint32}[component]
        array = np.ascontiguousarray(array, dtype=dtype)
        view = self.view(array.tobytes(), target)
        extra = {}
        if bounds:
            flat = array.reshape(len(array), -1)
            extra = {"min": flat.min(axis=0).tolist(), "max": flat.max(axis=0).tolist()}
        self.gltf.accessors.append(gl.Accessor(bufferView=view, componentType=component, count=len(array),
                                               type=kind, **extra))
        return len(self.gltf.accessors) - 1

    def finish(self) -> None:
        blob = b"".join(self.chunks)
        self.gltf.buffers.append(gl.Buffer(byteLength=len(blob)))
        self.gltf.set_binary_blob(blob)


def _vertex_normals(verts: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """[N, 3] area-weighted unit normals; isolated or degenerate vertices get +up."""
    corners = verts[triangles]
    face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normals = np.zeros_like(verts)
    for k in range(3):
        np.add.at(normals, triangles[:, k], face)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    up = np.tile([0.0, 0.0, 1.0], (len(verts), 1))
    return np.where(length > 1e-20, normals / np.maximum(length, 1e-30), up)


def _check_inputs(verts: np.ndarray, topology: MeshTopology, joints_world, deltas) -> None:
    if verts.shape != (topology.num_vertices, 3):
        raise TopologyMismatchError(f"verts_world has shape {tuple(verts.shape)}, the topology needs "
                                    f"[{topology.num_vertices}, 3]")
    if not np.isfinite(verts).all():
        raise InvalidMeshError("verts_world has non-finite values (NaN or inf); nothing was written")
    if topology.num_triangles == 0:
        raise InvalidMeshError("the topology has no triangles; there is nothing to export")
    if joints_world is not None:
        count = len(topology.joint_names)
        if joints_world.shape != (count, 3):
            raise TopologyMismatchError(f"joints_world has shape {tuple(joints_world.shape)}, the topology "
                                        f"has {count} joints: expected [{count}, 3]")
        if not np.isfinite(joints_world).all():
            raise InvalidMeshError("joints_world has non-finite values")
    if deltas is not None and deltas.shape != (len(topology.expression_names), topology.num_vertices, 3):
        raise TopologyMismatchError(f"expression deltas have shape {tuple(deltas.shape)}, expected "
                                    f"[{len(topology.expression_names)}, {topology.num_vertices}, 3]")


def _with_shape_keys(deltas: np.ndarray | None, names: list[str], shape_keys: Mapping[str, Any],
                     count: int) -> tuple[np.ndarray, list[str]]:
    """Expression deltas [E, N, 3] (or None) and names with the shape keys appended."""
    keys = {str(k): as_numpy(v, np.float64) for k, v in shape_keys.items()}
    for key, offsets in keys.items():
        if key in names:
            raise ExportError(f"shape key {key!r} has the name of one of the prior's expressions; rename it")
        if offsets.shape != (count, 3) or not np.isfinite(offsets).all():
            raise InvalidMeshError(f"shape key {key!r} must be finite [{count}, 3] offsets, got shape "
                                   f"{tuple(offsets.shape)}")
    stacked = np.stack(list(keys.values()))
    return (stacked if deltas is None else np.concatenate([deltas, stacked])), names + list(keys)


def _add_skeleton(gltf: gl.GLTF2, buffer: _Buffer, topology: MeshTopology, joints_gltf: np.ndarray) -> tuple[int, list[int]]:
    """Joint nodes, inverse bind matrices and the skin; returns (skin index, scene root nodes)."""
    parents = [int(p) for p in topology.joint_parents]
    count = len(parents)
    if len(parents) != len(topology.joint_names) or any(p < -1 or p >= count or p == j for j, p in enumerate(parents)):
        raise InvalidMeshError(f"joint_parents {parents} must name one parent in 0..{count - 1} (or −1) per joint")
    for start in range(count):  # a cycle would make the skeleton unloadable
        seen, joint = set(), start
        while joint != -1:
            if joint in seen:
                raise InvalidMeshError(f"joint_parents contain a cycle through joint {topology.joint_names[joint]!r}")
            seen.add(joint)
            joint = parents[joint]
    first = len(gltf.nodes)
    for j, (name, parent) in enumerate(zip(topology.joint_names, parents)):
        offset = joints_gltf[j] - (joints_gltf[parent] if parent >= 0 else 0.0)
        children = [first + c for c, p in enumerate(parents) if p == j]
        gltf.nodes.append(gl.Node(name=name, translation=offset.astype(np.float32).tolist(),
                                  children=children or []))
    inverse_bind = np.tile(np.eye(4), (count, 1, 1))
    inverse_bind[:, :3, 3] = -joints_gltf
    # glTF stores matrices column-major: transpose each before flattening.
    matrices = buffer.accessor(inverse_bind.transpose(0, 2, 1).reshape(count, 16), "MAT4", _FLOAT, target=None)
    roots = [first + j for j, p in enumerate(parents) if p == -1]
    if len(roots) == 1:
        skeleton, scene_roots = roots[0], roots
    else:  # several root joints: give them one common (non-joint) parent, as glTF requires
        gltf.nodes.append(gl.Node(name="skeleton_root", children=roots))
        skeleton = len(gltf.nodes) - 1
        scene_roots = [skeleton]
    gltf.skins.append(gl.Skin(name="skeleton", joints=list(range(first, first + count)),
                              inverseBindMatrices=matrices, skeleton=skeleton))
    return len(gltf.skins) - 1, scene_roots


def _add_image(gltf: gl.GLTF2, buffer: _Buffer, name: str, image: Any) -> int:
    """An embedded PNG image and a texture on it; returns the texture index."""
    view = buffer.view(image if isinstance(image, bytes) else encode_png(image))
    gltf.images.append(gl.Image(name=name, bufferView=view, mimeType="image/png"))
    gltf.textures.append(gl.Texture(sampler=0, source=len(gltf.images) - 1, name=name))
    return len(gltf.textures) - 1


def _add_material(gltf: gl.GLTF2, buffer: _Buffer, tile: int, texture: Any | None, orm: Any | None = None,
                  name: str | None = None) -> int:
    """The tile's material (``name``, default ``udim_<tile>``): baked albedo as base colour and, with
    ``orm``, one linear image read by both ``occlusionTexture`` (R) and ``metallicRoughnessTexture``
    (G roughness, B metalness); the factors are then 1, so the texture's values are the material's
    (glTF 2.0 §3.9.2). Images are named ``albedo.<tile>`` / ``orm.<tile>``, or after the material
    when it is named (a part's: ``albedo.<part>``)."""
    pbr = gl.PbrMetallicRoughness(metallicFactor=0.0, roughnessFactor=_ROUGHNESS)
    suffix = tile if name is None else name
    if texture is None:
        pbr.baseColorFactor = [0.8, 0.8, 0.8, 1.0]
    else:
        pbr.baseColorTexture = gl.TextureInfo(index=_add_image(gltf, buffer, f"albedo.{suffix}", texture))
    material = gl.Material(name=name or f"udim_{tile}", pbrMetallicRoughness=pbr)
    if orm is not None:
        index = _add_image(gltf, buffer, f"orm.{suffix}", orm)
        pbr.metallicFactor, pbr.roughnessFactor = 1.0, 1.0
        pbr.metallicRoughnessTexture = gl.TextureInfo(index=index)
        material.occlusionTexture = gl.OcclusionTextureInfo(index=index, strength=1.0)
    gltf.materials.append(material)
    return len(gltf.materials) - 1


def _tile_primitive(buffer: _Buffer, tile: int, triangles: np.ndarray, triangle_uvs: np.ndarray, uvs: np.ndarray,
                    positions: np.ndarray, normals: np.ndarray, skin: tuple[np.ndarray, np.ndarray] | None,
                    joint_type: int, deltas: np.ndarray | None) -> gl.Primitive:
    """One tile's triangles as a primitive, vertices split per (vertex, uv) pair; glTF-frame inputs."""
    keys = triangles.reshape(-1) * len(uvs) + triangle_uvs.reshape(-1)
    unique, inverse = np.unique(keys, return_inverse=True)
    vertex, uv_index = unique // len(uvs), unique % len(uvs)
    u0, v0 = tile_origin(tile)
    texcoord = np.stack([uvs[uv_index, 0] - u0, 1.0 - (uvs[uv_index, 1] - v0)], axis=1)
    attributes = gl.Attributes(
        POSITION=buffer.accessor(positions[vertex], "VEC3", _FLOAT, bounds=True),
        NORMAL=buffer.accessor(normals[vertex], "VEC3", _FLOAT),
        TEXCOORD_0=buffer.accessor(texcoord, "VEC2", _FLOAT))
    if skin is not None:
        for s in range(skin[0].shape[1] // 4):
            setattr(attributes, f"JOINTS_{s}", buffer.accessor(skin[0][vertex, 4 * s:4 * s + 4], "VEC4", joint_type))
            setattr(attributes, f"WEIGHTS_{s}", buffer.accessor(skin[1][vertex, 4 * s:4 * s + 4], "VEC4", _FLOAT))
    targets = [] if deltas is None else [
        gl.Attributes(POSITION=buffer.accessor(delta[vertex], "VEC3", _FLOAT, bounds=True)) for delta in deltas]
    index_type = _USHORT if len(unique) < 65535 else _UINT  # 65535 is the primitive-restart value
    return gl.Primitive(attributes=attributes, targets=targets, mode=gl.TRIANGLES,
                        indices=buffer.accessor(inverse.reshape(-1), "SCALAR", index_type, target=_ELEMENT_ARRAY_BUFFER))


def write_glb(path: str | Path, verts_world: Any, topology: MeshTopology,
              textures: Mapping[int, Any] | None = None, joints_world: Any | None = None,
              expression_deltas: Any | None = None, name: str = "morph",
              shape_keys: Mapping[str, Any] | None = None, animation: Any | None = None,
              orm: Mapping[int, Any] | None = None) -> Path:
    """Write one shape of a prior as a GLB file, atomically. See the module docstring.

    Args:
        verts_world: [N, 3] float, world frame (z-up, metres, front −y).
        topology: the prior's topology (render triangles, UVs, skin, expressions).
        textures: tile -> uint8 [H, W, 3] albedo (row 0 = top of the tile) or its PNG bytes, one
            per tile the mesh uses; None writes untextured grey materials.
        joints_world: [J, 3] joint positions of this shape (world frame); with a rigged topology
            it adds the skin, without it the GLB is unskinned.
        expression_deltas: [E, N, 3] world-frame offsets overriding ``topology.expression_deltas``
            (e.g. deltas fitted to this identity); None uses the topology's.
        name: mesh and node name (a topology made of parts names its meshes after them; ``name``
            then names the scene and the animation).
        shape_keys: name -> [N, 3] world-frame offsets written as extra morph targets after the
            expressions (e.g. ``pc1``… from :func:`~morph.export.shape_keys.component_shape_keys`).
        animation: a :class:`~morph.animation.clip.Clip` on this asset's joints and expression
            targets (:mod:`.glb_animation`); None writes no animation.
        orm: tile -> uint8 [H, W, 3] ORM image (R occlusion, G roughness, B metalness, linear;
            :mod:`morph.render.orm`) or its PNG bytes, one per tile; None: constant roughness, no occlusion.
    """
    verts = as_numpy(verts_world, np.float64)
    joints = None if joints_world is None or not topology.is_rigged else as_numpy(joints_world, np.float64)
    if expression_deltas is not None and len(topology.expression_names) == 0:
        raise TopologyMismatchError("expression_deltas were given but the topology names no expressions; "
                                    "morph targets need topology.expression_names")
    deltas = expression_deltas if expression_deltas is not None else topology.expression_deltas
    deltas = None if deltas is None or len(topology.expression_names) == 0 else as_numpy(deltas, np.float64)
    _check_inputs(verts, topology, joints, deltas)
    target_names = list(topology.expression_names) if deltas is not None else []
    if shape_keys:
        deltas, target_names = _with_shape_keys(deltas, target_names, shape_keys, len(verts))
    triangles = as_numpy(topology.triangles, np.int64)
    triangle_uvs = as_numpy(topology.triangle_uvs, np.int64)
    uvs = as_numpy(topology.uvs, np.float64)
    tile_of_triangle = polygon_tiles(topology)[as_numpy(topology.triangle_polygon, np.int64)]
    tiles = sorted(set(int(t) for t in tile_of_triangle))
    for what, images in (("texture", textures), ("ORM texture", orm)):
        missing = [tile for tile in tiles if images is not None and tile not in images]
        if missing:
            raise ExportError(f"no {what} for UDIM tiles {missing}; pass one image per tile in {tiles}")

    positions = morph_to_gltf(verts)
    normals = morph_to_gltf(_vertex_normals(verts, triangles))
    deltas_gltf = None if deltas is None else morph_to_gltf(deltas)
    skin = None
    if joints is not None:
        skin = skin_influence_sets(topology.skin_joints, topology.skin_weights, len(topology.joint_names))
    joint_type = _UBYTE if len(topology.joint_names) <= 256 else _USHORT

    gltf = gl.GLTF2(asset=gl.Asset(generator="morph (pygltflib)", version="2.0"))
    gltf.samplers.append(gl.Sampler(magFilter=9729, minFilter=9987, wrapS=33071, wrapT=33071))
    buffer = _Buffer(gltf)
    # (mesh name, [(tile, material name, triangle indices)]): one mesh per part, or one mesh of every tile
    parts = mesh_parts(topology)
    if parts:
        meshes = [(part.name, [(tile, material, part.triangles[tile_of_triangle[part.triangles] == tile])
                               for tile, material in part_material_names(part).items()]) for part in parts]
    else:
        meshes = [(name, [(tile, None, np.nonzero(tile_of_triangle == tile)[0]) for tile in tiles])]
    for mesh_name, pieces in meshes:
        primitives = []
        for tile, material, in_tile in pieces:
            primitive = _tile_primitive(buffer, tile, triangles[in_tile], triangle_uvs[in_tile], uvs, positions,
                                        normals, skin, joint_type, deltas_gltf)
            primitive.material = _add_material(gltf, buffer, tile, None if textures is None else textures[tile],
                                               None if orm is None else orm[tile], name=material)
            primitives.append(primitive)
        mesh = gl.Mesh(name=mesh_name, primitives=primitives)
        if deltas_gltf is not None:  # every part gets every target, so one weight drives them all
            mesh.weights = [0.0] * len(deltas_gltf)
            mesh.extras = {"targetNames": target_names}
        gltf.meshes.append(mesh)
        gltf.nodes.append(gl.Node(name=mesh_name, mesh=len(gltf.meshes) - 1))
    if not gltf.images:
        gltf.samplers = []
    mesh_nodes = list(range(len(meshes)))
    roots = list(mesh_nodes)
    if skin is not None:  # one skin, shared by every part's node
        skin_index, skeleton_roots = _add_skeleton(gltf, buffer, topology, morph_to_gltf(joints))
        for node in mesh_nodes:
            gltf.nodes[node].skin = skin_index
        roots += skeleton_roots
    if animation is not None:
        if len(animation.joint_names) and skin is None:
            raise TopologyMismatchError("the clip moves joints but this mesh has no skeleton (an unrigged prior, "
                                        "or no joints_world); a skeletal clip needs a rigged asset")
        if len(animation.joint_names) and tuple(animation.joint_names) != tuple(topology.joint_names):
            raise TopologyMismatchError("the clip's joints are not this asset's joints (names and order of "
                                        "topology.joint_names); retarget the clip onto this asset first")
        joint_nodes = gltf.skins[0].joints if skin is not None else []
        add_animation(gltf, buffer, animation, joint_nodes, [int(p) for p in topology.joint_parents] if skin else [],
                      mesh_nodes[0] if len(mesh_nodes) == 1 else mesh_nodes, target_names, name=f"{name} animation")
    gltf.scenes.append(gl.Scene(name=name, nodes=roots))
    gltf.scene = 0
    buffer.finish()
    path = Path(path)
    with atomic_path(path) as tmp:
        gltf.save_binary(str(tmp))
    return path
