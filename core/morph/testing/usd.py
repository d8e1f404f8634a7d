"""Checks of a run folder's ``mesh.usdc`` for any geometric prior (the tiny prior's, ictface's and the
body's tests use them; a third party's prior can too)::

    from morph.testing.usd import check_run_usd, write_prior_run

    folder = write_prior_run(tmp_path / "run", prior, "myprior", torch.zeros(prior.num_coefficients))
    check_run_usd(folder, prior, verts)   # verts: [N, 3] the prior's vertices at those coefficients

Everything is read back with Pixar's own code (``pxr``): the validators of ``UsdValidation``,
UsdSkel's skinning of the stage, and the stage's arrays, compared with the prior and with the
GLB of the same folder.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from morph.io.gltf import read_glb
from morph.export.udim import polygon_tiles
from morph.frames import MORPH_TO_Y_UP
from morph.export.usd_check import UsdContents, read_usd, validate_usd

__all__ = ["check_run_usd", "write_prior_run"]


def _dense(joints: np.ndarray, weights: np.ndarray, count: int) -> np.ndarray:
    dense = np.zeros((len(joints), count))
    np.add.at(dense, (np.repeat(np.arange(len(joints)), joints.shape[1]), joints.reshape(-1)), weights.reshape(-1))
    return dense


def _rotations(count: int, seed: int = 0) -> list:
    """Random joint rotations up to 30°, as Gf.Rotation."""
    from pxr import Gf

    rng = np.random.default_rng(seed)
    axes = rng.normal(size=(count, 3))
    return [Gf.Rotation(Gf.Vec3d(*map(float, a / np.linalg.norm(a))), float(rng.uniform(-30, 30))) for a in axes]


def _usd_posed_points(path: Path, rotations: list) -> np.ndarray:
    """Points UsdSkel computes with every joint rotated by ``rotations`` (a SkelAnimation in the session layer)."""
    from pxr import Gf, Usd, UsdGeom, UsdSkel, Vt

    stage = Usd.Stage.Open(str(path))
    stage.SetEditTarget(stage.GetSessionLayer())  # the file itself is not touched
    mesh = next(p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
    skeleton = UsdSkel.BindingAPI(mesh).GetInheritedSkeleton()
    rest = skeleton.GetRestTransformsAttr().Get()
    animation = UsdSkel.Animation.Define(stage, skeleton.GetPath().AppendChild("test_pose"))
    animation.CreateJointsAttr(skeleton.GetJointsAttr().Get())
    animation.CreateTranslationsAttr(Vt.Vec3fArray([Gf.Vec3f(m.ExtractTranslation()) for m in rest]))
    animation.CreateRotationsAttr(Vt.QuatfArray([Gf.Quatf(r.GetQuat()) for r in rotations]))
    animation.CreateScalesAttr(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * len(rest)))
    UsdSkel.BindingAPI.Apply(skeleton.GetPrim()).CreateAnimationSourceRel().SetTargets([animation.GetPath()])
    cache = UsdSkel.Cache()
    cache.Populate(UsdSkel.Root.Find(mesh), Usd.PrimDefaultPredicate)
    transforms = cache.GetSkelQuery(skeleton).ComputeSkinningTransforms(Usd.TimeCode.Default())
    points = UsdGeom.Mesh(mesh).GetPointsAttr().Get()
    assert cache.GetSkinningQuery(mesh).ComputeSkinnedPoints(transforms, points, Usd.TimeCode.Default())
    return np.array(points, dtype=np.float64)


def _glb_posed_points(verts: np.ndarray, topology, glb, rotations: list, order: list[int]) -> np.ndarray:
    """Linear blend skinning (column vectors, morph frame) from the GLB's joints and inverse bind matrices."""
    from pxr import Gf

    frame = np.eye(4)
    frame[:3, :3] = MORPH_TO_Y_UP  # morph -> glTF
    inverse_bind = np.linalg.inv(frame) @ glb.inverse_bind_matrices @ frame  # [J, 4, 4] morph frame
    parents = list(topology.joint_parents)
    world = [None] * len(parents)
    for j in order:  # parents first
        local = np.eye(4)
        local[:3, :3] = np.array(Gf.Matrix3d(rotations[j]), dtype=np.float64).T
        local[:3, 3] = glb.joints_world[j] - (glb.joints_world[parents[j]] if parents[j] >= 0 else 0.0)
        world[j] = local if parents[j] < 0 else world[parents[j]] @ local
    skinning = np.stack(world) @ inverse_bind
    dense = _dense(topology.skin_joints.numpy(), topology.skin_weights.numpy().astype(np.float64), len(parents))
    homogeneous = np.concatenate([verts, np.ones((len(verts), 1))], axis=1)
    blended = np.einsum("nj,jab->nab", dense / dense.sum(axis=1, keepdims=True), skinning)
    return np.einsum("nab,nb->na", blended, homogeneous)[:, :3]


def write_prior_run(folder: Path, prior, name: str, coefficients, shape_keys: int = 0) -> Path:
    """A run folder of ``prior`` (registry name ``name``) at ``coefficients`` [K], small textures."""
    import torch
    from omegaconf import OmegaConf

    from morph.prior import box_inverse
    from morph.run.writer import write_run_outputs
    from morph.testing.tiny_prior import tiny_textures

    coefficients = torch.as_tensor(coefficients, dtype=torch.float32)
    config = OmegaConf.create({"geometry": {"name": name}, "run": {"export_shape_keys": shape_keys}})
    return write_run_outputs(folder, prior, coefficients, box_inverse(coefficients, *prior.bounds),
                             tiny_textures(prior.topology, size=32), None, config, None, prior_name=name)


def check_run_usd(folder: Path, prior, verts: np.ndarray, expression_count: int | None = None,
                  shape_keys: int = 0) -> UsdContents:
    """Assert what a pipeline relies on in ``folder/mesh.usdc``; returns its contents."""
    path = Path(folder) / "mesh.usdc"
    errors = validate_usd(path)
    assert errors == [], errors
    usd = read_usd(path)
    topology = prior.topology
    assert usd.up_axis == "Z" and usd.meters_per_unit == 1.0
    assert np.allclose(usd.points, verts, atol=1e-6)  # world frame as is: z-up metres
    assert np.array_equal(usd.face_vertex_counts, topology.polygon_sizes.numpy())  # quads stay quads
    assert np.array_equal(usd.face_vertex_indices, topology.polygon_vertices.numpy())
    assert usd.st_interpolation == "faceVarying"
    assert np.array_equal(usd.st_indices, topology.polygon_uvs.numpy())
    assert np.allclose(usd.st, topology.uvs.numpy())
    tiles = polygon_tiles(topology)
    assert sorted(usd.subsets) == [f"udim_{t}" for t in sorted(set(tiles.tolist()))]
    for name, faces in usd.subsets.items():
        assert np.array_equal(faces, np.nonzero(tiles == int(name[5:]))[0])
        texture = usd.subset_textures[name]
        assert texture == f"./textures/albedo.{name[5:]}.png" and (Path(folder) / texture).is_file()

    glb = read_glb(Path(folder) / "mesh.glb")
    names = list(topology.expression_names)
    expected_shapes = names + [f"pc{k + 1}" for k in range(shape_keys)]
    assert usd.blend_shapes == glb.target_names == expected_shapes
    if expression_count is not None:
        assert len(topology.expression_names) == expression_count
    if names:
        assert np.allclose(usd.blend_shape_offsets[:len(names)], topology.expression_deltas.numpy(), atol=1e-7)
    if topology.is_rigged:
        assert usd.joint_names == glb.joint_names == list(topology.joint_names)
        assert len(usd.joints) == len(topology.joint_names) and all("." not in j for j in usd.joints)
        assert np.allclose(usd.bind_transforms[:, 3, :3], glb.joints_world, atol=1e-6)
        assert np.allclose(usd.geom_bind_transform, np.eye(4))
        width = int((_dense(topology.skin_joints.numpy(), topology.skin_weights.numpy(),
                            len(usd.joints)) > 0).sum(axis=1).max())
        assert usd.element_size == width  # every influence, no padding beyond the largest vertex
        assert np.allclose(usd.joint_weights.sum(axis=1), 1.0, atol=1e-6)
        assert np.allclose(_dense(usd.joint_indices, usd.joint_weights, len(usd.joints)),
                           _dense(topology.skin_joints.numpy(), topology.skin_weights.numpy(), len(usd.joints))
                           / topology.skin_weights.numpy().sum(axis=1, keepdims=True), atol=1e-6)
        assert np.abs(usd.rest_skinned_points - usd.points).max() < 1e-5  # UsdSkel at rest: the mesh itself
        rotations = _rotations(len(usd.joints))
        order = list(range(len(usd.joints)))
        posed = _usd_posed_points(path, rotations)
        assert np.abs(posed - usd.points).max() > 0.01  # the pose moves the mesh …
        assert np.abs(posed - _glb_posed_points(verts, topology, glb, rotations, order)).max() < 1e-4  # … as the GLB
    return usd
