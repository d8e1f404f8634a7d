"""GLB export: valid glTF, every skin influence, a skeleton for this shape, morph targets, y-up."""

from __future__ import annotations

import dataclasses
import io

import numpy as np
import pygltflib
import pytest
import torch
import trimesh
from PIL import Image

from morph.errors import MorphError, TopologyMismatchError
from morph.export import error_messages, morph_to_gltf, write_glb
from morph.testing.validators import assert_valid_gltf
from morph.io.gltf import accessor_array, read_glb
from morph.testing.tiny_prior import TINY_EXPRESSION_NAMES, TinyPrior, tiny_textures

COEFFS_A = torch.tensor([[0.5, -0.3, 0.2, 0.1]])
COEFFS_B = torch.tensor([[2.5, 1.0, -0.8, -2.0]])


@pytest.fixture(scope="module")
def prior():
    return TinyPrior()


@pytest.fixture(scope="module")
def textures(prior):
    return tiny_textures(prior.topology)


def _write(path, prior, textures, coeffs=COEFFS_A, **kwargs):
    verts, joints = prior.vertices(coeffs)[0], prior.joints(coeffs)[0]
    write_glb(path, verts, prior.topology, textures, joints, **kwargs)
    return verts, joints


@pytest.fixture
def glb(tmp_path, prior, textures):
    path = tmp_path / "mesh.glb"
    verts, joints = _write(path, prior, textures)
    return path, verts, joints, read_glb(path)


def _assert_valid(path):
    report = assert_valid_gltf(path, skip=True)
    return report


def test_khronos_validator_reports_no_errors_or_warnings(glb):
    report = _assert_valid(glb[0])
    assert report["issues"]["numWarnings"] == 0, error_messages(report, severity=1)
    assert report["info"]["hasSkins"] and report["info"]["hasMorphTargets"] and report["info"]["hasTextures"]


def test_unrigged_untextured_variants_are_valid(tmp_path, prior):
    verts = prior.vertices(COEFFS_A)[0]
    write_glb(tmp_path / "plain.glb", verts, prior.topology)
    _assert_valid(tmp_path / "plain.glb")
    contents = read_glb(tmp_path / "plain.glb")
    assert contents.joints_world is None and contents.primitives[0].base_color_png is None


def test_several_root_joints_get_a_common_root_and_stay_valid(tmp_path, prior, textures):
    topology = dataclasses.replace(prior.topology, joint_parents=(-1, 0, 1, 2, 3, 4, 3, 3, -1, -1))
    verts, joints = prior.vertices(COEFFS_A)[0], prior.joints(COEFFS_A)[0]
    write_glb(tmp_path / "roots.glb", verts, topology, textures, joints)
    _assert_valid(tmp_path / "roots.glb")
    assert np.allclose(read_glb(tmp_path / "roots.glb").joints_world, joints.numpy(), atol=1e-6)


def test_one_primitive_per_udim_tile_with_uvs_in_unit_square(glb, prior):
    contents = glb[3]
    assert [p.material for p in contents.primitives] == ["udim_1001", "udim_1002"]
    for primitive in contents.primitives:
        assert primitive.uvs.min() >= 0.0 and primitive.uvs.max() <= 1.0
    roof = contents.primitives[1]
    apex = np.argmax(roof.positions_world[:, 2])
    assert np.allclose(roof.uvs[apex], [0.5, 0.5])  # prior UV (1.5, 0.5) shifted by tile 1002
    # glTF's v runs down the image: the prior's (1.1, 0.1) near the tile bottom is v ≈ 0.9
    assert np.isclose(roof.uvs[:, 1].max(), 0.9, atol=1e-6)


def test_vertices_split_at_seams_and_triangles_preserved(glb, prior):
    contents = glb[3]
    assert sum(len(p.triangles) for p in contents.primitives) == prior.topology.num_triangles
    total_vertices = sum(len(p.positions_world) for p in contents.primitives)
    pairs = {(int(v), int(t)) for tri, tri_uv in zip(prior.topology.triangles, prior.topology.triangle_uvs)
             for v, t in zip(tri, tri_uv)}
    assert total_vertices == len(pairs) == 19 > prior.topology.num_vertices
    for primitive in contents.primitives:  # each split vertex sits on one of the shape's vertices
        distances = np.linalg.norm(primitive.positions_world[:, None] - glb[1].numpy()[None], axis=2)
        assert np.allclose(distances.min(axis=1), 0.0, atol=1e-6)


def test_axes_are_y_up_with_the_front_towards_plus_z(glb):
    path, verts = glb[0], glb[1].numpy()
    gltf = pygltflib.GLTF2.load_binary(str(path))
    raw = np.concatenate([accessor_array(gltf, p.attributes.POSITION) for p in gltf.meshes[0].primitives])
    assert np.isclose(raw[:, 1].max(), verts[:, 2].max())  # glTF +y = morph +z
    assert np.isclose(raw[:, 2].max(), -verts[:, 1].min())  # glTF +z = morph −y (the front)
    assert np.allclose(morph_to_gltf([[0.0, -1.0, 0.0]]), [[0.0, 0.0, 1.0]])


def test_skin_weights_sum_to_one_and_sets_are_padded_to_four(glb):
    for primitive in glb[3].primitives:
        assert primitive.weights.shape[1] == 12  # 9 influences -> 3 sets of 4
        assert np.allclose(primitive.weights.sum(axis=1), 1.0, atol=1e-6)
        unused = primitive.weights == 0
        assert (primitive.joints[unused] == 0).all()


def _dense(joints, weights, num_joints):
    dense = np.zeros((len(joints), num_joints))
    np.add.at(dense, (np.repeat(np.arange(len(joints)), joints.shape[1]), joints.reshape(-1)), weights.reshape(-1))
    return dense


def test_every_influence_is_kept_including_the_nine_influence_vertex(glb, prior):
    topology = prior.topology
    expected = _dense(topology.skin_joints.numpy(), topology.skin_weights.numpy(), len(topology.joint_names))
    verts = glb[1].numpy()
    for primitive in glb[3].primitives:
        source = np.linalg.norm(primitive.positions_world[:, None] - verts[None], axis=2).argmin(axis=1)
        got = _dense(primitive.joints.astype(np.int64), primitive.weights, len(topology.joint_names))
        assert np.allclose(got, expected[source], atol=1e-6)
    roof = glb[3].primitives[1]
    apex = int(np.argmax(roof.positions_world[:, 2]))
    assert int((roof.weights[apex] > 0).sum()) == 9


def test_skeleton_is_placed_for_this_shape(tmp_path, glb, prior, textures):
    contents = glb[3]
    assert contents.joint_names == list(prior.topology.joint_names)
    assert np.allclose(contents.joints_world, glb[2].numpy(), atol=1e-6)
    # inverse bind matrices undo each joint's rest transform: IBM · joint = origin (glTF frame)
    joints_gltf = morph_to_gltf(glb[2].numpy())
    homogeneous = np.concatenate([joints_gltf, np.ones((len(joints_gltf), 1))], axis=1)
    assert np.allclose(np.einsum("jab,jb->ja", contents.inverse_bind_matrices, homogeneous)[:, :3], 0.0, atol=1e-6)
    _write(tmp_path / "b.glb", prior, textures, coeffs=COEFFS_B)
    other = read_glb(tmp_path / "b.glb").joints_world
    assert np.abs(other - contents.joints_world).max() > 0.01  # two shapes, two skeletons


def test_morph_targets_match_the_expressions(glb, prior):
    contents = glb[3]
    assert contents.target_names == list(TINY_EXPRESSION_NAMES)
    deltas = prior.topology.expression_deltas.numpy()
    verts = glb[1].numpy()
    for primitive in contents.primitives:
        assert primitive.targets.shape[0] == len(TINY_EXPRESSION_NAMES)
        source = np.linalg.norm(primitive.positions_world[:, None] - verts[None], axis=2).argmin(axis=1)
        assert np.allclose(primitive.targets, deltas[:, source], atol=1e-7)


def test_expression_override_replaces_the_topologys_deltas(tmp_path, prior, textures):
    override = torch.full_like(prior.topology.expression_deltas, 0.01)
    _write(tmp_path / "o.glb", prior, textures, expression_deltas=override)
    assert np.allclose(read_glb(tmp_path / "o.glb").primitives[0].targets, 0.01)


def test_base_colour_is_the_baked_texture(glb, textures):
    for tile, primitive in zip((1001, 1002), glb[3].primitives):
        image = np.asarray(Image.open(io.BytesIO(primitive.base_color_png)).convert("RGB"))
        assert np.array_equal(image, textures[tile])


def test_trimesh_loads_it_with_the_right_counts(glb, prior):
    scene = trimesh.load(glb[0], process=False)
    meshes = list(scene.geometry.values())
    assert sum(len(m.faces) for m in meshes) == prior.topology.num_triangles
    assert sum(len(m.vertices) for m in meshes) == 19
    assert all(m.visual.uv is not None for m in meshes)
    processed = trimesh.load(glb[0], force="mesh")
    assert len(processed.faces) == prior.topology.num_triangles


def test_bad_input_is_refused_before_writing(tmp_path, prior, textures):
    verts, joints = prior.vertices(COEFFS_A)[0], prior.joints(COEFFS_A)[0]
    with pytest.raises(MorphError, match=r"UDIM tiles \[1002\]"):
        write_glb(tmp_path / "a.glb", verts, prior.topology, {1001: textures[1001]}, joints)
    with pytest.raises(TopologyMismatchError, match=r"\[10, 3\]"):
        write_glb(tmp_path / "b.glb", verts, prior.topology, textures, joints[:3])
    assert list(tmp_path.iterdir()) == []
