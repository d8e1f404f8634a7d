"""Read back and validate what :func:`~morph.export.write_usd` wrote, with Pixar's own code.

``validate_usd`` runs every validator of ``pxr.UsdValidation``'s registry (usd-core 26.11: 30
of them — UsdSkel binding, geometry subsets, material bindings, shader/Sdr compliance, stage
metadata, composition, …) through one ``ValidationContext``. ``read_usd`` returns the arrays of
the first mesh (or a named one; ``read_usd_meshes``: every mesh, one per part of a mesh made of
parts) as numpy, with the points UsdSkel itself computes at the skeleton's rest pose
(``UsdSkel.SkinningQuery.ComputeSkinnedPoints``), so tests and tools can check the skin without
a 3D package. ``usd_posed_points`` evaluates an animated file at a time code the same way
(blend shapes through ``UsdSkel.BlendShapeQuery``, then ``SkinningQuery``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputFileError
from ..input_paths import path_problem
from ..io.usd import import_pxr, pxr_error_reason

__all__ = ["validate_usd", "read_usd", "read_usd_meshes", "UsdContents", "usd_posed_points"]


def _open(path: str | Path):
    import_pxr()
    from pxr import Usd

    path = Path(path)
    problem = path_problem(path)
    if problem:
        raise InputFileError(f"USD file {path} {problem}; pass a .usd, .usda, .usdc or .usdz file")
    try:
        stage = Usd.Stage.Open(str(path))
    except Exception as exc:  # noqa: BLE001 - pxr raises Tf.ErrorException, whose text is its C++ call sites
        raise InputFileError(f"USD cannot open {path} ({pxr_error_reason(exc)}); the file is damaged or not USD: "
                             f"export it again") from None
    if stage is None:
        raise InputFileError(f"USD cannot open {path}; the file is damaged or not USD: export it again")
    return stage


def validate_usd(path: str | Path, severity: str = "error") -> list[str]:
    """``"VALIDATOR at PRIM: message"`` for every issue of ``severity`` ("error", or "warning" for both)."""
    from pxr import UsdValidation

    stage = _open(path)
    registry = UsdValidation.ValidationRegistry()
    context = UsdValidation.ValidationContext(registry.GetOrLoadAllValidators())
    wanted = {UsdValidation.ValidationErrorType.Error}
    if severity == "warning":
        wanted.add(UsdValidation.ValidationErrorType.Warn)
    messages = []
    for error in context.Validate(stage):
        if error.GetType() in wanted:
            sites = ", ".join(str(site.GetPrim().GetPath()) for site in error.GetSites() if site.GetPrim()) or "stage"
            messages.append(f"{error.GetValidator().GetMetadata().name if error.GetValidator() else error.GetName()} "
                            f"at {sites}: {error.GetMessage()}")
    return messages


@dataclass
class UsdContents:
    """The first mesh of a USD file, as numpy (points in the stage's frame and units).

    points [N, 3]; face_vertex_counts [P]; face_vertex_indices [C]; st [T, 2] and st_indices [C]
    (−1 without an index); subsets: name -> face indices [n]; subset_textures: name -> texture
    asset path of its bound material (None without one); joints (paths) and joint_names [J];
    bind_transforms / rest_transforms [J, 4, 4] (USD row-vector layout: translation in row 3);
    joint_indices / joint_weights [N, I]; blend_shapes: names; blend_shape_offsets [B, N, 3]
    dense; rest_skinned_points [N, 3] from UsdSkel at the rest pose (None without joints).
    """

    up_axis: str
    meters_per_unit: float
    points: np.ndarray
    face_vertex_counts: np.ndarray
    face_vertex_indices: np.ndarray
    st: np.ndarray
    st_indices: np.ndarray
    st_interpolation: str
    subsets: dict[str, np.ndarray] = field(default_factory=dict)
    subset_textures: dict[str, str | None] = field(default_factory=dict)
    joints: list[str] = field(default_factory=list)
    joint_names: list[str] = field(default_factory=list)
    bind_transforms: np.ndarray | None = None
    rest_transforms: np.ndarray | None = None
    joint_indices: np.ndarray | None = None
    joint_weights: np.ndarray | None = None
    element_size: int = 0
    geom_bind_transform: np.ndarray | None = None
    blend_shapes: list[str] = field(default_factory=list)
    blend_shape_offsets: np.ndarray | None = None
    rest_skinned_points: np.ndarray | None = None
    name: str = ""  # the Mesh prim's name (a part's, in a mesh made of parts)


def _texture_of(material) -> str | None:
    from pxr import Usd, UsdShade

    if not material:
        return None
    for prim in Usd.PrimRange(material.GetPrim()):
        shader = UsdShade.Shader(prim)
        if shader and shader.GetIdAttr().Get() == "UsdUVTexture":
            value = shader.GetInput("file").Get()
            return value.path if value is not None else None
    return None


def _skin(contents: UsdContents, stage, mesh) -> None:
    from pxr import Usd, UsdSkel, Vt

    binding = UsdSkel.BindingAPI(mesh.GetPrim())
    skeleton = binding.GetInheritedSkeleton()
    if not skeleton:
        return
    contents.joints = [str(j) for j in skeleton.GetJointsAttr().Get() or []]
    contents.joint_names = [str(j) for j in (skeleton.GetJointNamesAttr().Get() or contents.joints)]
    if contents.joints:
        contents.bind_transforms = np.array(skeleton.GetBindTransformsAttr().Get(), dtype=np.float64)
        contents.rest_transforms = np.array(skeleton.GetRestTransformsAttr().Get(), dtype=np.float64)
        indices, weights = binding.GetJointIndicesPrimvar(), binding.GetJointWeightsPrimvar()
        contents.element_size = int(indices.GetElementSize())
        contents.joint_indices = np.array(indices.Get(), dtype=np.int64).reshape(-1, contents.element_size)
        contents.joint_weights = np.array(weights.Get(), dtype=np.float64).reshape(-1, int(weights.GetElementSize()))
        contents.geom_bind_transform = np.array(binding.GetGeomBindTransformAttr().Get(), dtype=np.float64)
    contents.blend_shapes = [str(b) for b in binding.GetBlendShapesAttr().Get() or []]
    if contents.blend_shapes:
        offsets = np.zeros((len(contents.blend_shapes), len(contents.points), 3))
        for b, target in enumerate(binding.GetBlendShapeTargetsRel().GetTargets()):
            shape = UsdSkel.BlendShape(stage.GetPrimAtPath(target))
            values = np.array(shape.GetOffsetsAttr().Get(), dtype=np.float64)
            point_indices = shape.GetPointIndicesAttr().Get()
            if not len(values):  # a sparse shape that moves none of this mesh's points (a layer it misses)
                continue
            offsets[b, np.array(point_indices, dtype=np.int64) if point_indices else slice(None)] = values
        contents.blend_shape_offsets = offsets
    if not contents.joints:
        return
    root = UsdSkel.Root.Find(mesh.GetPrim())
    cache = UsdSkel.Cache()
    cache.Populate(root, Usd.PrimDefaultPredicate)
    query = cache.GetSkinningQuery(mesh.GetPrim())
    transforms = cache.GetSkelQuery(skeleton).ComputeSkinningTransforms(Usd.TimeCode.Default())
    points = Vt.Vec3fArray.FromNumpy(contents.points.astype(np.float32))
    if query and query.ComputeSkinnedPoints(transforms, points, Usd.TimeCode.Default()):
        contents.rest_skinned_points = np.array(points, dtype=np.float64)


def _meshes(stage, path) -> list:
    from pxr import UsdGeom

    meshes = [UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    if not meshes:
        raise InputFileError(f"{path} holds no Mesh prim")
    return meshes


def _pick(meshes: list, name: str | None, path):
    if name is None:
        return meshes[0]
    found = [m for m in meshes if m.GetPrim().GetName() == name]
    if not found:
        raise InputFileError(f"{path} has no Mesh prim named {name!r}; its meshes are "
                             f"{[m.GetPrim().GetName() for m in meshes]}")
    return found[0]


def read_usd_meshes(path: str | Path) -> dict[str, UsdContents]:
    """Every ``Mesh`` of a USD file, by prim name (one per part of a mesh made of parts)."""
    stage = _open(path)
    return {mesh.GetPrim().GetName(): _contents(stage, mesh) for mesh in _meshes(stage, path)}


def read_usd(path: str | Path, mesh: str | None = None) -> UsdContents:
    """The first ``Mesh`` of a USD file, or the one whose prim is named ``mesh`` (see :class:`UsdContents`)."""
    stage = _open(path)
    return _contents(stage, _pick(_meshes(stage, path), mesh, path))


def _contents(stage, mesh) -> UsdContents:
    from pxr import UsdGeom, UsdShade

    st = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st")
    corners = len(mesh.GetFaceVertexIndicesAttr().Get())
    contents = UsdContents(
        up_axis=str(UsdGeom.GetStageUpAxis(stage)), meters_per_unit=float(UsdGeom.GetStageMetersPerUnit(stage)),
        points=np.array(mesh.GetPointsAttr().Get(), dtype=np.float64),
        face_vertex_counts=np.array(mesh.GetFaceVertexCountsAttr().Get(), dtype=np.int64),
        face_vertex_indices=np.array(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64),
        st=np.array(st.Get(), dtype=np.float64).reshape(-1, 2) if st else np.zeros((0, 2)),
        st_indices=np.array(st.GetIndices(), dtype=np.int64) if st and st.IsIndexed() else np.full(corners, -1),
        st_interpolation=str(st.GetInterpolation()) if st else "", name=mesh.GetPrim().GetName())
    for subset in UsdShade.MaterialBindingAPI(mesh.GetPrim()).GetMaterialBindSubsets():
        name = subset.GetPrim().GetName()
        contents.subsets[name] = np.array(subset.GetIndicesAttr().Get(), dtype=np.int64)
        material, _ = UsdShade.MaterialBindingAPI(subset.GetPrim()).ComputeBoundMaterial()
        contents.subset_textures[name] = _texture_of(material)
    _skin(contents, stage, mesh)
    return contents


def usd_posed_points(path: str | Path, time_code: float, mesh: str | None = None) -> np.ndarray:
    """[N, 3] points of the first mesh (or the one named ``mesh``) as UsdSkel poses them at
    ``time_code`` (its bound animation).

    Blend-shape weights of that time are applied first (``BlendShapeQuery``), then the skin
    (``SkinningQuery.ComputeSkinnedPoints`` with the skeleton's skinning transforms).
    """
    from pxr import Usd, UsdGeom, UsdSkel, Vt

    stage = _open(path)
    mesh = _pick(_meshes(stage, path), mesh, path).GetPrim()
    time = Usd.TimeCode(float(time_code))
    cache = UsdSkel.Cache()
    cache.Populate(UsdSkel.Root.Find(mesh), Usd.PrimDefaultPredicate)
    query = cache.GetSkinningQuery(mesh)
    skeleton = cache.GetSkelQuery(UsdSkel.BindingAPI(mesh).GetInheritedSkeleton())
    points = Vt.Vec3fArray(UsdGeom.Mesh(mesh).GetPointsAttr().Get())
    shapes = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(mesh))
    animation = skeleton.GetAnimQuery()
    if shapes.GetNumBlendShapes() and animation:
        weights = animation.ComputeBlendShapeWeights(time)
        mapper = query.GetBlendShapeMapper()
        if mapper is not None and not mapper.IsIdentity():
            weights = mapper.Remap(weights)
        if len(weights):
            sub_weights, blend_indices, sub_indices = shapes.ComputeSubShapeWeights(weights)
            shapes.ComputeDeformedPoints(sub_weights, blend_indices, sub_indices,
                                         shapes.ComputeBlendShapePointIndices(), shapes.ComputeSubShapePointOffsets(),
                                         points)
    if len(skeleton.GetJointOrder()):
        transforms = skeleton.ComputeSkinningTransforms(time)
        if not query.ComputeSkinnedPoints(transforms, points, time):
            raise InputFileError(f"UsdSkel could not skin the mesh of {path} at time code {time_code}")
    return np.array(points, dtype=np.float64)
