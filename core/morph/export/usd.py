"""USD export (Pixar's ``usd-core``): source polygons, UDIM materials, UsdSkel skin and blend shapes.

What a film/VFX pipeline (Solaris, Maya, Omniverse, Unreal's USD stage) gets from ``mesh.usdc``:

* **Stage.** ``upAxis = "Z"``, ``metersPerUnit = 1``: morph's world frame (z-up, metres, front
  −y) is written as is, no axis swap (the GLB rotates to glTF's y-up; USD declares its axis, so
  importers rotate if their scene is y-up). ``defaultPrim`` is the root, of kind ``component``.
* **Mesh.** The prior's polygons in the prior's order (quads stay quads: ``faceVertexCounts`` are
  the source polygon sizes), ``subdivisionScheme = "none"`` (the shape is final, not a cage),
  right-handed counter-clockwise winding as in the prior. UVs are ``primvars:st``, face-varying
  and *indexed* with the prior's own UV indices, UDIM offsets kept; st and OBJ ``vt`` share the
  convention (t = 0 at the image bottom), so no flip.
* **Tiles.** One ``GeomSubset`` per UDIM tile (family ``materialBind``, type ``partition``),
  each bound to a ``UsdPreviewSurface`` material whose ``UsdUVTexture`` reads that tile's PNG by a
  relative path (``./textures/albedo.<tile>.png``); a ``UsdTransform2d`` moves the tile's st into
  [0, 1]. With ``orm_for_tile`` a second ``UsdUVTexture`` reads the tile's ORM texture raw
  (linear) and its ``r``, ``g``, ``b`` outputs drive the surface's ``occlusion``, ``roughness``
  and ``metallic``. Concrete files rather than the ``<UDIM>`` token, which not every renderer resolves.
* **Skin (UsdSkel).** ``SkelRoot`` > ``Skeleton`` with the prior's joints as paths (parents
  before children, names made path-safe; the exact names in ``jointNames``, in the GLB's order),
  ``bindTransforms`` (world, translation to this shape's joint) equal to the inverses of the GLB's
  inverse bind matrices and ``restTransforms`` (relative to the parent, identity rotation) equal
  to the GLB's joint nodes — the skeleton is placed for this shape. Every influence is kept:
  ``primvars:skel:jointIndices``/``jointWeights`` with ``elementSize`` = the largest number of
  influences of any vertex, rows summing to 1; ``skel:geomBindTransform`` is the identity.
* **Parts.** A topology whose ``tile_names`` names parts (:mod:`.parts`: a dressed body) gets one
  ``Mesh`` prim per part (``<root>/<part>``, instead of ``<root>/Mesh``) under the one
  ``SkelRoot``, each with its own points (the part's vertices only), ``st`` primvar, material
  subsets (materials named after the part, ``<part>_<tile>`` when it spans several tiles), skin
  primvars and blend shapes (every part has every blend shape, so one weight drives them all),
  each bound to the one ``Skeleton``.
* **Blend shapes.** Expression targets and optional shape keys (``pc1``…, see
  :mod:`.shape_keys`) as ``UsdSkelBlendShape`` children of the mesh (offsets in metres; sparse
  ``pointIndices`` where fewer than ¾ of the vertices move). An unrigged prior with blend shapes
  gets a joint-less ``Skeleton``, which UsdSkel needs to apply them.
* **Animation.** ``animation=`` a :class:`~morph.animation.clip.Clip` adds a ``UsdSkelAnimation``
  (``<root>/Animation``) bound to the skeleton through ``skel:animationSource``: ``joints`` as
  the skeleton's, time-sampled ``translations`` (each joint's rest offset; the roots' plus the
  clip's root translation), ``rotations`` (quatf, the clip's local rotations — USD keeps morph's
  axes, so no conversion) and ``scales`` (1), and for expressions ``blendShapes`` (every blend
  shape of the mesh) with time-sampled ``blendShapeWeights`` (0 for shapes the clip does not
  drive). Time code k is frame k; ``timeCodesPerSecond`` = ``framesPerSecond`` = the clip's
  fps, start 0, end T − 1.

Why ``.usdc`` (binary crate) and not ``.usda``: measured on the ICT face (23,823 vertices, 53
blend shapes) the crate file is 3× smaller (7.2 vs 21.3 MB), written 2.5× and read 8× faster;
on the body (13,718 vertices, 104 joints, 52 blend shapes) 1.6 vs 4.5 MB (README, "USD").
``.usda`` is diffable text; ``write_usd`` writes it when the path ends in ``.usda``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..atomic import atomic_path
from ..errors import ExportError, InvalidMeshError, OutputPathError, TopologyMismatchError
from ..io.usd import USD_SUFFIXES, import_pxr
from ..types import DEFAULT_ROUGHNESS, MeshTopology
from .glb_animation import hemisphere_continuous
from .skin import skin_influence_sets
from ..arrays import as_numpy
from .parts import mesh_parts, part_material_names, part_topology
from .udim import polygon_tiles, tile_origin

__all__ = ["write_usd"]

_ROUGHNESS = DEFAULT_ROUGHNESS  # as the GLB without an ORM texture: MPFB2's skin roughness, a dielectric
_GREY = (0.8, 0.8, 0.8)
_SPARSE_FRACTION = 0.75  # below this fraction of moving vertices, indices + offsets are smaller


def _identifier(name: str, taken: set[str]) -> str:
    """A valid, unused prim name for ``name`` (``spine.001`` -> ``spine_001``)."""
    from pxr import Tf

    base = Tf.MakeValidIdentifier(str(name)) or "_"
    candidate, n = base, 2
    while candidate in taken:
        candidate, n = f"{base}_{n}", n + 1
    taken.add(candidate)
    return candidate


def _joint_order(parents: Sequence[int], names: Sequence[str]) -> list[int]:
    """Joint indices with every parent before its children (UsdSkel's rule), stable otherwise."""
    count = len(parents)
    if count != len(names) or any(p < -1 or p >= count or p == j for j, p in enumerate(parents)):
        raise InvalidMeshError(f"joint_parents {list(parents)} must name one parent in 0..{count - 1} "
                               f"(or −1) per joint")
    order, placed = [], set()
    while len(order) < count:
        ready = [j for j in range(count) if j not in placed and (parents[j] == -1 or parents[j] in placed)]
        if not ready:
            stuck = next(j for j in range(count) if j not in placed)
            raise InvalidMeshError(f"joint_parents contain a cycle through joint {names[stuck]!r}")
        order += ready
        placed.update(ready)
    if all(p < j for j, p in enumerate(parents)):
        return list(range(count))  # already parents-first: keep the prior's (and the GLB's) order
    return order


def _joint_paths(order: list[int], parents: Sequence[int], names: Sequence[str]) -> list[str]:
    paths: dict[int, str] = {}
    taken: dict[str, set[str]] = {}
    for j in order:
        parent = paths.get(parents[j], "")
        element = _identifier(names[j], taken.setdefault(parent, set()))
        paths[j] = f"{parent}/{element}" if parent else element
    return [paths[j] for j in order]


def _translation(offset) -> Any:
    from pxr import Gf

    matrix = Gf.Matrix4d(1.0)
    matrix.SetTranslateOnly(Gf.Vec3d(*map(float, offset)))
    return matrix


def _add_skeleton(stage, path: str, topology: MeshTopology, joints_world: np.ndarray | None):
    """The Skeleton prim; returns (skeleton, old joint index -> new joint index or None)."""
    from pxr import UsdSkel, Vt

    skeleton = UsdSkel.Skeleton.Define(stage, path)
    if joints_world is None:  # blend shapes only: UsdSkel applies them through a (joint-less) skeleton
        skeleton.CreateJointsAttr(Vt.TokenArray([]))
        return skeleton, None
    parents = [int(p) for p in topology.joint_parents]
    names = [str(n) for n in topology.joint_names]
    order = _joint_order(parents, names)
    skeleton.CreateJointsAttr(Vt.TokenArray(_joint_paths(order, parents, names)))
    skeleton.CreateJointNamesAttr(Vt.TokenArray([names[j] for j in order]))
    skeleton.CreateBindTransformsAttr(Vt.Matrix4dArray([_translation(joints_world[j]) for j in order]))
    rest = [_translation(joints_world[j] - (joints_world[parents[j]] if parents[j] >= 0 else 0.0)) for j in order]
    skeleton.CreateRestTransformsAttr(Vt.Matrix4dArray(rest))
    remap = np.empty(len(order), dtype=np.int64)
    remap[order] = np.arange(len(order))
    return skeleton, remap


def _texture_reader(stage, path: str, file: str, color_space: str, placement):
    """A ``UsdUVTexture`` at ``path`` reading ``file`` (relative to the layer) at the tile's st."""
    from pxr import Sdf, UsdShade

    image = UsdShade.Shader.Define(stage, path)
    image.CreateIdAttr("UsdUVTexture")
    image.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(file))
    image.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set(color_space)
    for axis in ("wrapS", "wrapT"):
        image.CreateInput(axis, Sdf.ValueTypeNames.Token).Set("clamp")
    image.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
        placement.CreateOutput("result", Sdf.ValueTypeNames.Float2))
    return image


def _add_material(stage, path: str, tile: int, texture: str | None, orm: str | None = None):
    """The tile's UsdPreviewSurface: albedo (sRGB) as diffuseColor; with ``orm``, one ``raw`` (linear)
    UsdUVTexture whose r, g, b outputs drive occlusion, roughness and metallic."""
    from pxr import Gf, Sdf, UsdShade

    material = UsdShade.Material.Define(stage, path)
    surface = UsdShade.Shader.Define(stage, f"{path}/surface")
    surface.CreateIdAttr("UsdPreviewSurface")
    roughness = surface.CreateInput("roughness", Sdf.ValueTypeNames.Float)
    metallic = surface.CreateInput("metallic", Sdf.ValueTypeNames.Float)
    roughness.Set(_ROUGHNESS)
    metallic.Set(0.0)
    diffuse = surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f)
    material.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    if texture is None:
        diffuse.Set(Gf.Vec3f(*_GREY))
    if texture is None and orm is None:
        return material
    reader = UsdShade.Shader.Define(stage, f"{path}/st_reader")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    placement = UsdShade.Shader.Define(stage, f"{path}/tile_placement")
    placement.CreateIdAttr("UsdTransform2d")
    placement.CreateInput("in", Sdf.ValueTypeNames.Float2).ConnectToSource(
        reader.CreateOutput("result", Sdf.ValueTypeNames.Float2))
    u0, v0 = tile_origin(tile)
    placement.CreateInput("translation", Sdf.ValueTypeNames.Float2).Set(Gf.Vec2f(-u0, -v0))
    if texture is not None:
        image = _texture_reader(stage, f"{path}/albedo", texture, "sRGB", placement)
        diffuse.ConnectToSource(image.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
    if orm is not None:
        image = _texture_reader(stage, f"{path}/orm", orm, "raw", placement)
        occlusion = surface.CreateInput("occlusion", Sdf.ValueTypeNames.Float)
        for channel, target in (("r", occlusion), ("g", roughness), ("b", metallic)):
            target.ConnectToSource(image.CreateOutput(channel, Sdf.ValueTypeNames.Float))
    return material


def _add_blend_shapes(stage, mesh_path: str, binding, shapes: Mapping[str, np.ndarray], taken: set[str]) -> None:
    from pxr import Sdf, UsdSkel, Vt

    tokens, targets = [], []
    for name, offsets in shapes.items():
        prim_name = _identifier(name, taken)
        shape = UsdSkel.BlendShape.Define(stage, f"{mesh_path}/{prim_name}")
        moving = np.nonzero(np.abs(offsets).max(axis=1) > 0)[0]
        if len(moving) < _SPARSE_FRACTION * len(offsets):
            shape.CreatePointIndicesAttr(Vt.IntArray.FromNumpy(moving.astype(np.int32)))
            offsets = offsets[moving]
        shape.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(offsets, dtype=np.float32)))
        tokens.append(str(name))
        targets.append(Sdf.Path(f"{mesh_path}/{prim_name}"))
    binding.CreateBlendShapesAttr(Vt.TokenArray(tokens))
    binding.CreateBlendShapeTargetsRel().SetTargets(targets)


def _check_inputs(verts: np.ndarray, topology: MeshTopology, joints, shapes: Mapping[str, np.ndarray]) -> None:
    if verts.shape != (topology.num_vertices, 3):
        raise TopologyMismatchError(f"verts_world has shape {tuple(verts.shape)}, the topology needs "
                                    f"[{topology.num_vertices}, 3]")
    if not np.isfinite(verts).all():
        raise InvalidMeshError("verts_world has non-finite values (NaN or inf); nothing was written")
    if joints is not None:
        count = len(topology.joint_names)
        if joints.shape != (count, 3) or not np.isfinite(joints).all():
            raise InvalidMeshError(f"joints_world must be finite [{count}, 3], got shape {tuple(joints.shape)}")
    for name, offsets in shapes.items():
        if offsets.shape != verts.shape or not np.isfinite(offsets).all():
            raise InvalidMeshError(f"blend shape {name!r} must be finite [{len(verts)}, 3] offsets, "
                                   f"got shape {tuple(offsets.shape)}")


def _blend_shapes(topology: MeshTopology, expression_deltas, shape_keys) -> dict[str, np.ndarray]:
    shapes: dict[str, np.ndarray] = {}
    deltas = expression_deltas if expression_deltas is not None else topology.expression_deltas
    if deltas is not None and len(topology.expression_names):
        deltas = as_numpy(deltas, np.float32)
        if len(deltas) != len(topology.expression_names):
            raise TopologyMismatchError(f"{len(deltas)} expression deltas for "
                                        f"{len(topology.expression_names)} expression names")
        shapes.update(zip(topology.expression_names, deltas))
    for name, offsets in (shape_keys or {}).items():
        if name in shapes:
            raise ExportError(f"shape key {name!r} has the name of one of the prior's expressions; rename it")
        shapes[name] = as_numpy(offsets, np.float32)
    return shapes


def _check_animation(clip, topology: MeshTopology, joints, shapes: Mapping[str, np.ndarray]) -> None:
    from ..errors import InputFileError

    if clip is None:
        return
    if len(clip.joint_names):
        if joints is None:
            raise TopologyMismatchError("the clip moves joints but this mesh has no skeleton (an unrigged prior, "
                                        "or no joints_world); a skeletal clip needs a rigged asset")
        if tuple(clip.joint_names) != tuple(topology.joint_names):
            raise TopologyMismatchError("the clip's joints are not this asset's joints (names and order of "
                                        "topology.joint_names); retarget the clip onto this asset first")
    unknown = [n for n in clip.expression_names if n not in shapes]
    if unknown:
        raise InputFileError(f"the clip drives expression targets {unknown[:5]} that the asset does not have; "
                             f"its blend shapes are {list(shapes)[:8]}{'…' if len(shapes) > 8 else ''}")
    if clip.num_frames < 1 or not (len(clip.joint_names) or len(clip.expression_names)):
        raise InputFileError("the clip moves no joint and drives no expression of this asset; nothing to animate")


def _add_animation(stage, path: str, skeleton, remap, topology: MeshTopology, joints_world, shape_names: list[str],
                   clip) -> None:
    """The UsdSkelAnimation of ``clip`` at ``path``, bound to ``skeleton`` (module docstring)."""
    from pxr import Gf, UsdSkel, Vt

    animation = UsdSkel.Animation.Define(stage, path)
    count = clip.num_frames
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(max(count - 1, 0))
    stage.SetTimeCodesPerSecond(float(clip.fps))
    stage.SetFramesPerSecond(float(clip.fps))
    if remap is not None:
        animation.CreateJointsAttr(skeleton.GetJointsAttr().Get())
        order = np.argsort(remap)  # new (USD) index -> prior's joint index
        parents = np.asarray(topology.joint_parents, dtype=np.int64)[order]
        heads = joints_world[order]
        rest = heads - np.where((parents >= 0)[:, None], joints_world[np.maximum(parents, 0)], 0.0)
        roots = parents < 0
        translations, rotations = animation.CreateTranslationsAttr(), animation.CreateRotationsAttr()
        animation.CreateScalesAttr(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * len(order)))
        if len(clip.joint_names):
            quaternions = hemisphere_continuous(np.asarray(clip.rotations, dtype=np.float64)[:, order])
            travel = np.asarray(clip.root_translation, dtype=np.float64)
        else:  # expressions only, on a rigged asset: the skeleton stays at rest
            quaternions = np.tile([0.0, 0.0, 0.0, 1.0], (count, len(order), 1))
            travel = np.zeros((count, 3))
        for t in range(count):
            offsets = rest + np.where(roots[:, None], travel[t], 0.0)
            translations.Set(Vt.Vec3fArray.FromNumpy(offsets.astype(np.float32)), t)
            rotations.Set(Vt.QuatfArray([Gf.Quatf(float(q[3]), float(q[0]), float(q[1]), float(q[2]))
                                         for q in quaternions[t]]), t)
    else:
        animation.CreateJointsAttr(Vt.TokenArray([]))
    if len(clip.expression_names):
        index = {name: b for b, name in enumerate(shape_names)}
        table = np.zeros((count, len(shape_names)), dtype=np.float32)
        table[:, [index[n] for n in clip.expression_names]] = np.asarray(clip.expression_weights, dtype=np.float32)
        animation.CreateBlendShapesAttr(Vt.TokenArray(shape_names))
        weights = animation.CreateBlendShapeWeightsAttr()
        for t in range(count):
            weights.Set(Vt.FloatArray.FromNumpy(table[t]), t)
    UsdSkel.BindingAPI.Apply(skeleton.GetPrim()).CreateAnimationSourceRel().SetTargets([animation.GetPath()])


def _add_mesh(stage, mesh_path: str, materials_path: str, verts: np.ndarray, topology: MeshTopology,
              material_for_tile: Mapping[int, str], material_names: set[str],
              texture_for_tile: Mapping[int, str] | None, orm_for_tile: Mapping[int, str] | None):
    """The ``Mesh`` prim of ``topology`` at ``mesh_path`` ([n, 3] ``verts``), one material per tile under
    ``materials_path`` bound through a ``GeomSubset``; returns (mesh, names taken among its children)."""
    from pxr import Sdf, UsdGeom, UsdShade, Vt

    mesh = UsdGeom.Mesh.Define(stage, mesh_path)
    points = verts.astype(np.float32)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points))
    mesh.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(np.stack([points.min(axis=0), points.max(axis=0)])))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(as_numpy(topology.polygon_sizes, np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(as_numpy(topology.polygon_vertices, np.int32)))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying)
    st.Set(Vt.Vec2fArray.FromNumpy(as_numpy(topology.uvs, np.float32)))
    st.SetIndices(Vt.IntArray.FromNumpy(as_numpy(topology.polygon_uvs, np.int32)))

    if not stage.GetPrimAtPath(materials_path):  # after the first mesh, as files before parts had it
        UsdGeom.Scope.Define(stage, materials_path)
    tile_of_polygon = polygon_tiles(topology)
    mesh_children: set[str] = set()
    for tile in sorted(set(int(t) for t in tile_of_polygon)):
        material_name = _identifier(material_for_tile[tile], material_names)
        material = _add_material(stage, f"{materials_path}/{material_name}", tile,
                                 None if texture_for_tile is None else str(texture_for_tile[tile]),
                                 None if orm_for_tile is None else str(orm_for_tile[tile]))
        faces = np.nonzero(tile_of_polygon == tile)[0].astype(np.int32)
        subset = UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).CreateMaterialBindSubset(
            _identifier(material_name, mesh_children), Vt.IntArray.FromNumpy(faces), UsdGeom.Tokens.face)
        UsdShade.MaterialBindingAPI.Apply(subset.GetPrim()).Bind(material)
    UsdShade.MaterialBindingAPI(mesh.GetPrim()).SetMaterialBindSubsetsFamilyType(UsdGeom.Tokens.partition)
    return mesh, mesh_children


def write_usd(path: str | Path, verts_world: Any, topology: MeshTopology,
              texture_for_tile: Mapping[int, str] | None = None, joints_world: Any | None = None,
              expression_deltas: Any | None = None, shape_keys: Mapping[str, Any] | None = None,
              name: str = "morph", animation: Any | None = None, orm_for_tile: Mapping[int, str] | None = None) -> Path:
    """Write one shape of a prior as a USD layer (``.usdc``, ``.usda`` or ``.usd``), atomically.

    Args:
        verts_world: [N, 3] float, world frame (z-up, metres, front −y).
        topology: the prior's topology (polygons, UVs, skin, expressions).
        texture_for_tile: tile -> texture path relative to the file's folder (e.g.
            ``./textures/albedo.1001.png``) for every tile the polygons use; None writes grey
            untextured materials.
        joints_world: [J, 3] joints of this shape (world frame); with a rigged topology it adds
            the skin, without it the file is unskinned.
        expression_deltas: [E, N, 3] world-frame offsets overriding ``topology.expression_deltas``.
        shape_keys: name -> [N, 3] extra blend shapes (e.g. ``pc1``… from
            :func:`~morph.export.shape_keys.component_shape_keys`), after the expressions.
        name: root prim name (made path-safe).
        animation: a :class:`~morph.animation.clip.Clip` on this asset's joints and blend shapes;
            None writes no animation.
        orm_for_tile: tile -> path of its ORM texture relative to the file's folder (e.g.
            ``./textures/orm.1001.png``; :mod:`morph.render.orm`), read raw (linear) into the
            surface's occlusion (r), roughness (g) and metallic (b); None: constant roughness.
    """
    import_pxr()
    from pxr import Kind, Usd, UsdGeom, UsdSkel, Vt

    path = Path(path)
    if path.suffix not in USD_SUFFIXES:
        raise ExportError(f"{path} must end in one of {', '.join(USD_SUFFIXES)} (the USD file formats)")
    verts = as_numpy(verts_world, np.float64)
    joints = None if joints_world is None or not topology.is_rigged else as_numpy(joints_world, np.float64)
    shapes = _blend_shapes(topology, expression_deltas, shape_keys)
    _check_inputs(verts, topology, joints, shapes)
    tile_of_polygon = polygon_tiles(topology)
    tiles = sorted(set(int(t) for t in tile_of_polygon))
    for what, files in (("texture_for_tile", texture_for_tile), ("orm_for_tile", orm_for_tile)):
        missing = [tile for tile in tiles if files is not None and tile not in files]
        if missing:
            raise ExportError(f"{what} has no texture for UDIM tiles {missing}; give one per tile in {tiles}")

    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    _check_animation(animation, topology, joints, shapes)
    skinned = joints is not None or bool(shapes)
    root_path = "/" + _identifier(name, set())
    root = (UsdSkel.Root if skinned else UsdGeom.Xform).Define(stage, root_path)
    stage.SetDefaultPrim(root.GetPrim())
    Usd.ModelAPI(root.GetPrim()).SetKind(Kind.Tokens.component)

    # (mesh prim path, its topology, its vertices in the full mesh or None, tile -> material name)
    parts = mesh_parts(topology)
    if parts:
        taken = {"Materials", "Skeleton", "Animation"}
        meshes = [(f"{root_path}/{_identifier(part.name, taken)}", part_topology(topology, part), part.vertices,
                   part_material_names(part)) for part in parts]
    else:
        meshes = [(f"{root_path}/Mesh", topology, None, {tile: f"udim_{tile}" for tile in tiles})]
    material_names: set[str] = set()
    prims = []
    for mesh_path, mesh_topology, vertices, materials in meshes:
        points = verts if vertices is None else verts[vertices]
        mesh, children = _add_mesh(stage, mesh_path, f"{root_path}/Materials", points, mesh_topology, materials,
                                   material_names, texture_for_tile, orm_for_tile)
        prims.append((mesh, children, mesh_path, mesh_topology, vertices))

    if skinned:
        skeleton, remap = _add_skeleton(stage, f"{root_path}/Skeleton", topology, joints)
        for mesh, children, mesh_path, mesh_topology, vertices in prims:  # every part bound to the one skeleton
            binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
            binding.CreateSkeletonRel().SetTargets([skeleton.GetPath()])
            if remap is not None:
                indices, weights = skin_influence_sets(mesh_topology.skin_joints, mesh_topology.skin_weights,
                                                       len(topology.joint_names), multiple=1)
                width = indices.shape[1]
                binding.CreateJointIndicesPrimvar(False, width).Set(
                    Vt.IntArray.FromNumpy(remap[indices].astype(np.int32).reshape(-1)))
                binding.CreateJointWeightsPrimvar(False, width).Set(Vt.FloatArray.FromNumpy(weights.reshape(-1)))
                binding.CreateGeomBindTransformAttr(_translation((0.0, 0.0, 0.0)))
            if shapes:
                part_shapes = shapes if vertices is None else {n: o[vertices] for n, o in shapes.items()}
                _add_blend_shapes(stage, mesh_path, binding, part_shapes, children)
        if animation is not None:
            _add_animation(stage, f"{root_path}/Animation", skeleton, remap, topology, joints, list(shapes), animation)

    layer = stage.GetRootLayer()
    layer.documentation = (f"morph: one shape of prior {name!r}; z-up metres; source polygons; "
                           f"UsdSkel skeleton placed for this shape")
    with atomic_path(path) as tmp:
        if not layer.Export(str(tmp)):
            raise OutputPathError(f"USD could not write {path}; is the folder writable?")
    return path
