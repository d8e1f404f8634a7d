"""glTF 2.0 files (``.glb``/``.gltf``) read with pygltflib: any file's JSON and buffers, checked; a GLB
morph wrote, decoded into numpy arrays in morph's world frame.

* :func:`parse_gltf` turns a file's bytes (read once by the caller) into a ``pygltflib.GLTF2`` with its
  buffers checked against what they declare (a truncated ``.glb``, a ``.gltf`` whose ``.bin`` is
  missing or cut is refused naming the file) and, for a ``.gltf``, its external buffers pulled in;
  :func:`load_gltf` reads the file and parses it. :func:`moves_nodes` says whether its animations
  carry skeletal motion. The animation reader (:mod:`morph.animation.gltf_motion`) takes this object.
* :func:`read_glb` reads back what :func:`~morph.export.write_glb` wrote (every mesh: one, or one
  per part of a mesh made of parts, :meth:`GlbContents.parts`): pygltflib parses the JSON
  but returns accessors as raw bytes; :func:`accessor_array` decodes the few accessor layouts morph
  writes (tightly packed, no sparse storage) so tests and tools can check skins, joints and morph
  targets without a 3D package.

Writing a GLB is asset assembly (skins, materials, morph targets, animation, VRM): it stays in
:mod:`morph.export.glb`, which builds the ``GLTF2`` with pygltflib directly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pygltflib as gl

from ..errors import InputFileError
from ..frames import gltf_to_morph

__all__ = ["accessor_array", "read_glb", "GlbPrimitive", "GlbContents", "GLTF_SUFFIXES", "parse_gltf",
           "load_gltf", "moves_nodes"]

#: the glTF 2.0 file suffixes: the binary container and the JSON file (with its buffers beside it)
GLTF_SUFFIXES = (".glb", ".gltf")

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
    mesh: str = ""  # the name of the glTF mesh it belongs to (a part's name in a mesh made of parts)


@dataclass
class GlbContents:
    """Every mesh's primitives, in file order (a mesh made of parts has one mesh per part); the
    skin (one, shared by every part) and the morph-target names (the same on every part)."""

    primitives: list[GlbPrimitive]
    joint_names: list[str] = field(default_factory=list)
    joints_world: np.ndarray | None = None  # [J, 3] morph frame, from the node hierarchy
    inverse_bind_matrices: np.ndarray | None = None  # [J, 4, 4] glTF frame, row-major
    target_names: list[str] = field(default_factory=list)
    mesh_names: list[str] = field(default_factory=list)
    skinned_meshes: list[str] = field(default_factory=list)  # names of the meshes whose node has the skin

    def parts(self) -> dict[str, list[GlbPrimitive]]:
        """mesh name -> its primitives (one entry for a one-part file)."""
        return {name: [p for p in self.primitives if p.mesh == name] for name in self.mesh_names}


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
    """Decode every mesh (and the skin) of a GLB written by morph: one mesh, or one per part."""
    gltf = gl.GLTF2.load_binary(str(path))
    if not gltf.meshes:
        raise InputFileError(f"{path} has no mesh")
    names = [mesh.name or f"mesh_{m}" for m, mesh in enumerate(gltf.meshes)]
    primitives = []
    for mesh, mesh_name in zip(gltf.meshes, names):
        primitives += _primitives(gltf, mesh, mesh_name)
    mesh = gltf.meshes[0]
    contents = GlbContents(primitives=primitives, target_names=list((mesh.extras or {}).get("targetNames", [])),
                           mesh_names=names)
    skinned = [node for node in gltf.nodes if node.mesh is not None and node.skin is not None]
    if skinned:
        skin = gltf.skins[skinned[0].skin]
        contents.skinned_meshes = [names[node.mesh] for node in skinned]
        contents.joint_names = [gltf.nodes[j].name for j in skin.joints]
        contents.joints_world = _joint_positions(gltf, skin)
        matrices = accessor_array(gltf, skin.inverseBindMatrices).reshape(-1, 4, 4)
        contents.inverse_bind_matrices = matrices.transpose(0, 2, 1).astype(np.float64)
    return contents


def _primitives(gltf: gl.GLTF2, mesh: gl.Mesh, mesh_name: str) -> list[GlbPrimitive]:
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
            base_color_png=_image_bytes(gltf, material), mesh=mesh_name))
    return primitives


def parse_gltf(path: Path, data: bytes) -> gl.GLTF2:
    """``data``, the bytes of glTF file ``path`` (``.glb``: binary; otherwise JSON), as a checked ``GLTF2``
    whose buffers are all in its binary blob (a ``.gltf``'s ``.bin`` files are read from beside it).

    ``InputFileError`` naming the file and the fix when it is not glTF or its buffers are short or missing.
    """
    import warnings

    path = Path(path)
    # pygltflib warns (as UserWarning, with its source path) about buffers it cannot identify and
    # about .bin files "orphaned" by a conversion: noise in front of the one message below
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            if path.suffix.lower() == ".glb":
                gltf = gl.GLTF2.load_from_bytes(data)
            else:
                gltf = gl.GLTF2.gltf_from_json(data.decode("utf-8"))
        except Exception as error:  # pygltflib raises several types for damaged files
            raise InputFileError(f"{path}: not a readable glTF file ({type(error).__name__}: {error}); "
                                 f"export it again as glTF 2.0 (.glb or .gltf)") from None
        if gltf is None:
            raise InputFileError(f"{path}: not a readable glTF file; export it again as glTF 2.0 (.glb or .gltf)")
        gltf._path, gltf._name = path.parent, path.name  # as pygltflib's own load: external buffers resolve beside it
        _check_buffers(path, gltf)
        if path.suffix.lower() != ".glb":
            try:
                gltf.convert_buffers(gl.BufferFormat.BINARYBLOB)
            except Exception as error:
                raise InputFileError(f"{path}: cannot read its buffers ({error}); keep the .bin files next to "
                                     f"the .gltf or export a .glb") from None
    return gltf


def load_gltf(path: str | Path) -> gl.GLTF2:
    """Read glTF file ``path`` and :func:`parse_gltf` it."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as error:
        raise InputFileError(f"{path}: cannot read the glTF file ({error.strerror or error}); check the path") from None
    return parse_gltf(path, data)


def _check_buffers(path: Path, gltf: gl.GLTF2) -> None:
    """``InputFileError`` naming the missing or short file when a buffer holds fewer bytes than it declares
    (a truncated .glb, a .gltf whose .bin is missing or cut): accessors would otherwise fail as unreadable."""
    for number, buffer in enumerate(gltf.buffers or []):
        declared = int(buffer.byteLength or 0)
        uri = buffer.uri or ""
        if uri.startswith("data:"):
            continue
        if not uri:  # the GLB's own binary chunk
            have = len(gltf.binary_blob() or b"")
            if have < declared:
                raise InputFileError(f"{path}: the file is cut short: its binary chunk holds {have} of the "
                                     f"{declared} bytes it declares (a download or copy that stopped early?); "
                                     f"copy or export the .glb again")
            continue
        where = path.parent / uri
        if not where.is_file():
            raise InputFileError(f"{path}: its buffer {number} is the file {uri}, which is missing ({where} "
                                 f"{'is a folder' if where.is_dir() else 'does not exist'}); keep {uri} next to "
                                 f"the .gltf, or export a .glb (one file)")
        have = where.stat().st_size
        if have < declared:
            raise InputFileError(f"{path}: its buffer file {where} holds {have} of the {declared} bytes the "
                                 f".gltf declares (cut short?); copy or export {uri} again")


def moves_nodes(gltf: gl.GLTF2) -> bool:
    """Whether the file's animations move nodes (rotation/translation/scale), i.e. carry skeletal motion
    (an animation of only ``weights`` channels drives morph targets)."""
    return any(channel.target.path in ("rotation", "translation", "scale")
               for animation in (gltf.animations or []) for channel in (animation.channels or []))
