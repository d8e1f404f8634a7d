"""USD export: Pixar's validators pass, quads/UVs/UDIM subsets, UsdSkel skin equal to the GLB's, blend shapes,
shape components as shape keys (USD and GLB), and USD in edit / swap-texture / score."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from morph.errors import ConfigError, MorphError
from morph.export import component_shape_keys, write_glb, write_usd
from morph.testing.validators import assert_valid_gltf
from morph.io.gltf import read_glb
from morph.export.usd_check import read_usd, validate_usd
from morph.prior import box_inverse
from morph.run.writer import plugins_lock, write_run_outputs
from morph.testing.tiny_prior import (TINY_EXPRESSION_NAMES, TinyPrior, registered_tiny_prior, tiny_textures,
                                      write_tiny_run)
from morph.testing.usd import check_run_usd

COEFFS = torch.tensor([0.5, -0.3, 0.2, 0.1])


@pytest.fixture(scope="module")
def prior():
    return TinyPrior()


@pytest.fixture(autouse=True)
def tiny():
    with registered_tiny_prior() as cls:
        yield cls


def _run(folder, prior, shape_keys=0, coefficients=COEFFS):
    config = OmegaConf.create({"geometry": {"name": prior.name, "seed": prior.config.seed},
                               "run": {"seed": 0, "export_shape_keys": shape_keys}, "optim": {"clip_box": True}})
    return write_run_outputs(folder, prior, coefficients, box_inverse(coefficients, *prior.bounds),
                             tiny_textures(prior.topology), None, config, plugins_lock(config))


def _verts(prior, coefficients=COEFFS):
    return prior.vertices(coefficients[None])[0].numpy()


def test_run_folder_usd_passes_every_pixar_validator_and_matches_prior_and_glb(tmp_path, prior):
    folder = write_tiny_run(tmp_path / "run", COEFFS)
    usd = check_run_usd(folder, prior, _verts(prior), expression_count=len(TINY_EXPRESSION_NAMES))
    assert usd.element_size == 9  # the roof apex has nine influences, all kept
    assert (usd.face_vertex_counts == 4).sum() == 5  # the walls stay quads


def test_the_validators_do_report_a_broken_stage(tmp_path, prior):
    from pxr import Sdf

    folder = write_tiny_run(tmp_path / "run", COEFFS)
    layer = Sdf.Layer.FindOrOpen(str(folder / "mesh.usdc"))
    broken = Sdf.Layer.CreateNew(str(tmp_path / "broken.usda"))
    broken.TransferContent(layer)
    broken.GetPrimAtPath(f"/{layer.defaultPrim}").typeName = "Xform"  # the skinned mesh loses its SkelRoot
    broken.Save()
    errors = validate_usd(tmp_path / "broken.usda")
    assert any("SkelRoot" in e for e in errors), errors


def test_crate_is_the_run_format_and_usda_text_holds_the_same_stage(tmp_path, prior):
    verts, joints = _verts(prior), prior.joints(COEFFS[None])[0]
    write_usd(tmp_path / "a.usdc", verts, prior.topology, None, joints)
    write_usd(tmp_path / "a.usda", verts, prior.topology, None, joints)
    assert (tmp_path / "a.usda").read_text().startswith("#usda 1.0")
    assert (tmp_path / "a.usdc").read_bytes()[:8] == b"PXR-USDC"
    crate, text = read_usd(tmp_path / "a.usdc"), read_usd(tmp_path / "a.usda")
    assert np.array_equal(crate.points, text.points) and crate.joints == text.joints
    assert validate_usd(tmp_path / "a.usda") == []


def test_untextured_materials_are_grey_and_valid(tmp_path, prior):
    write_usd(tmp_path / "plain.usdc", _verts(prior), prior.topology)
    usd = read_usd(tmp_path / "plain.usdc")
    assert set(usd.subset_textures.values()) == {None} and usd.joints == []
    assert validate_usd(tmp_path / "plain.usdc") == []


def test_unrigged_prior_with_expressions_gets_blend_shapes_on_a_jointless_skeleton(tmp_path, prior):
    topology = dataclasses.replace(prior.topology, skin_joints=None, skin_weights=None, joint_names=(),
                                   joint_parents=())
    write_usd(tmp_path / "face.usdc", _verts(prior), topology)
    usd = read_usd(tmp_path / "face.usdc")
    assert usd.joints == [] and usd.blend_shapes == list(TINY_EXPRESSION_NAMES)
    assert validate_usd(tmp_path / "face.usdc") == []


def test_joint_names_that_are_not_usd_identifiers_become_safe_paths_and_keep_their_names(tmp_path, prior):
    names = ("root", "hips.001", "spine", "chest", "neck", "head", "arm l", "arm-r", "1leg", "1leg")
    topology = dataclasses.replace(prior.topology, joint_names=names)
    write_usd(tmp_path / "odd.usdc", _verts(prior), topology, None, prior.joints(COEFFS[None])[0])
    usd = read_usd(tmp_path / "odd.usdc")
    assert usd.joint_names == list(names)
    assert usd.joints[1] == "root/hips_001" and usd.joints[8] != usd.joints[9]  # siblings stay distinct
    assert validate_usd(tmp_path / "odd.usdc") == []


def test_children_listed_before_their_parents_are_reordered_parents_first(tmp_path, prior):
    # swap joints 0 and 1: "hips" (now index 0) has parent "root" (now index 1)
    topo = prior.topology
    swap = np.array([1, 0, 2, 3, 4, 5, 6, 7, 8, 9])
    parents = tuple(int(swap[p]) if p >= 0 else -1 for p in np.array(topo.joint_parents)[swap])
    topology = dataclasses.replace(topo, joint_names=tuple(np.array(topo.joint_names)[swap]), joint_parents=parents,
                                   skin_joints=torch.as_tensor(swap)[topo.skin_joints])
    joints = prior.joints(COEFFS[None])[0][torch.as_tensor(swap)]
    write_usd(tmp_path / "order.usdc", _verts(prior), topology, None, joints)
    usd = read_usd(tmp_path / "order.usdc")
    assert usd.joint_names[:2] == ["root", "hips"]
    assert validate_usd(tmp_path / "order.usdc") == []
    assert np.abs(usd.rest_skinned_points - usd.points).max() < 1e-5


def test_shape_keys_are_components_scaled_to_their_box(prior):
    keys = component_shape_keys(prior, 3)
    assert list(keys) == ["pc1", "pc2", "pc3"]
    upper = prior.bounds[1]
    for k, offsets in enumerate(keys.values()):
        # weight 1 on the run's shape = that component moved by its box's upper bound
        moved = COEFFS.clone()
        moved[k] += upper[k]
        assert np.allclose(_verts(prior) + offsets, _verts(prior, moved), atol=1e-6)
    with pytest.raises(ConfigError, match=r"export_shape_keys=5.*at most 4"):
        component_shape_keys(prior, 5)


def test_run_with_shape_keys_writes_them_into_glb_and_usd(tmp_path, prior):
    folder = _run(tmp_path / "keys", prior, shape_keys=2)
    check_run_usd(folder, prior, _verts(prior), shape_keys=2)
    glb = read_glb(folder / "mesh.glb")
    assert glb.target_names == [*TINY_EXPRESSION_NAMES, "pc1", "pc2"]
    usd = read_usd(folder / "mesh.usdc")
    keys = component_shape_keys(prior, 2)
    assert np.allclose(usd.blend_shape_offsets[-2:], np.stack(list(keys.values())), atol=1e-7)
    for primitive in glb.primitives:  # each split GLB vertex carries its source vertex's offsets
        source = np.linalg.norm(primitive.positions_world[:, None] - _verts(prior)[None], axis=2).argmin(axis=1)
        assert np.allclose(primitive.targets[-2:], np.stack(list(keys.values()))[:, source], atol=1e-7)
    report = assert_valid_gltf(folder / "mesh.glb", skip=True)


def test_too_many_shape_keys_is_refused_before_anything_is_written(tmp_path, prior):
    with pytest.raises(ConfigError, match="export_shape_keys=9"):
        _run(tmp_path / "bad", prior, shape_keys=9)
    assert not (tmp_path / "bad").exists() or not any((tmp_path / "bad").glob("mesh.*"))


def test_shape_key_named_like_an_expression_is_refused(tmp_path, prior):
    verts = _verts(prior)
    clash = {TINY_EXPRESSION_NAMES[0]: np.zeros_like(verts)}
    with pytest.raises(MorphError, match="rename it"):
        write_glb(tmp_path / "a.glb", verts, prior.topology, shape_keys=clash)
    with pytest.raises(MorphError, match="rename it"):
        write_usd(tmp_path / "a.usdc", verts, prior.topology, shape_keys=clash)


def test_wrong_suffix_and_missing_tile_texture_are_refused(tmp_path, prior):
    with pytest.raises(MorphError, match=r"\.usdc, \.usda, \.usd"):
        write_usd(tmp_path / "a.usdz", _verts(prior), prior.topology)
    with pytest.raises(MorphError, match=r"UDIM tiles \[1002\]"):
        write_usd(tmp_path / "a.usdc", _verts(prior), prior.topology, {1001: "./textures/albedo.1001.png"})
    assert list(tmp_path.iterdir()) == []


def test_edit_and_swap_texture_write_the_usd_of_their_new_shape(tmp_path, prior):
    from morph.run.editing import edit_run, swap_texture

    a = _run(tmp_path / "a", prior, shape_keys=1)
    b = write_tiny_run(tmp_path / "b", torch.tensor([-1.0, 1.0, 0.5, -2.0]), texture_seed=3)
    edited = edit_run(a, {"pc1": 2.5}, tmp_path / "edited").folder
    moved = COEFFS.clone()
    moved[0] = 2.5
    check_run_usd(edited, prior, _verts(prior, moved), shape_keys=1)  # the edit keeps the run's shape-key setting
    swapped = swap_texture(a, b, tmp_path / "swapped")
    check_run_usd(swapped, prior, _verts(prior), shape_keys=1)


def test_score_reads_a_morph_usd_like_its_glb(tmp_path, prior):
    from morph.io.mesh_file import load_mesh_file

    folder = write_tiny_run(tmp_path / "run", COEFFS)
    usd, glb = load_mesh_file(folder / "mesh.usdc"), load_mesh_file(folder / "mesh.glb")
    assert usd.topology.num_triangles == glb.topology.num_triangles == prior.topology.num_triangles
    assert usd.albedo_sources == ("texture", "texture")
    assert torch.allclose(usd.verts_world.min(0).values, glb.verts_world.min(0).values, atol=1e-6)
    assert torch.allclose(usd.verts_world.max(0).values, glb.verts_world.max(0).values, atol=1e-6)
    textures = tiny_textures(prior.topology)
    assert [np.array_equal(t, textures[tile]) for t, tile in zip(usd.textures.values(), (1001, 1002))] == [True, True]


def test_score_reads_a_y_up_usd_in_centimetres_from_another_tool(tmp_path):
    from pxr import Usd, UsdGeom

    from morph.io.mesh_file import load_mesh_file

    stage = Usd.Stage.CreateNew(str(tmp_path / "other.usda"))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    mesh = UsdGeom.Mesh.Define(stage, "/quad")
    mesh.CreatePointsAttr([(0, 0, 0), (100, 0, 0), (100, 200, 0), (0, 200, 0)])  # 2 m tall along +y
    mesh.CreateFaceVertexCountsAttr([4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    mesh.CreateDisplayColorPrimvar().Set([(1.0, 0.0, 0.0)])
    stage.GetRootLayer().Save()
    loaded = load_mesh_file(tmp_path / "other.usda")
    assert loaded.topology.num_triangles == 2 and loaded.albedo_sources == ("display colour",)
    assert np.isclose(float(loaded.verts_world[:, 2].max()), 2.0)  # y-up centimetres -> z-up metres
    assert tuple(next(iter(loaded.textures.values()))[0, 0]) == (255, 0, 0)


def test_print_config_shows_export_shape_keys(monkeypatch, capsys):
    from tests.cli.helpers import morph

    assert morph(monkeypatch, "run", "--print-config", "-p", "x") == 0
    assert "export_shape_keys: 0" in capsys.readouterr().out


@pytest.mark.slow  # a two-step run with the fake diffusion prior (~5 s)
def test_morph_run_with_shape_keys_writes_a_valid_usd(monkeypatch, tmp_path, prior):
    from morph.registry import register_plugin, unregister_plugin
    from morph.testing.fakes import FakeDiffusionPrior
    from tests.cli.helpers import morph

    register_plugin("diffusion", FakeDiffusionPrior)
    try:
        code = morph(monkeypatch, "run", "--geom", "tiny", "--diffusion", "fake", "-p", "a house", "-o",
                     tmp_path / "run", "-n", "2", "--device", "cpu", "schedule.low_resolution=32",
                     "schedule.high_resolution=32", "schedule.low_resolution_steps=1", "appearance.log2_table_size=12",
                     "run.texture_resolution=32", "run.turntable_resolution=32", "run.preview_every=0",
                     "run.export_shape_keys=2")
    finally:
        unregister_plugin("diffusion", FakeDiffusionPrior.name)
    assert code == 0
    folder = tmp_path / "run"
    coefficients = torch.tensor(list(json.loads((folder / "coefficients.json").read_text())["coefficients"].values()))
    check_run_usd(folder, prior, _verts(prior, coefficients), shape_keys=2)
