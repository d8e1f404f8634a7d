"""The ictface prior on the real ICT-FaceKit files: counts, shapes, expressions, UVs, frame."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from morph_ictface import ICTFacePrior, world_to_ict
from morph_ictface.layout import ICT_TO_WORLD_ROTATION
from morph_ictface.testing import obj_faces, obj_vertices

pytestmark = pytest.mark.slow  # the session's first use converts 153 OBJ files (~6 s)


def _unit(k: int, size: int = 100) -> torch.Tensor:
    coeffs = torch.zeros(1, size)
    coeffs[0, k] = 1.0
    return coeffs


def test_full_mesh_counts_as_published(full_prior):
    topology = full_prior.topology
    assert topology.num_vertices == 26719
    assert (topology.num_quads, topology.num_polygon_triangles) == (25836, 548)
    assert topology.num_triangles == 2 * 25836 + 548
    assert topology.udim_tiles == [1001, 1002, 1003, 1004, 1005, 1006, 1007]
    assert full_prior.vertices(torch.zeros(1, 100)).shape == (1, 26719, 3)


def test_face_and_head_are_the_all_quad_prefix(face_prior, full_prior):
    topology = face_prior.topology
    assert topology.num_vertices == 11248
    assert (topology.num_quads, topology.num_polygon_triangles) == (11144, 0)
    assert topology.udim_tiles == [1001, 1002]
    assert int(topology.triangles.max()) == 11247
    coeffs = torch.randn(2, 100)
    assert torch.allclose(face_prior.vertices(coeffs), full_prior.vertices(coeffs)[:, :11248], atol=1e-6)
    n = int(face_prior.topology.polygon_sizes.sum())
    assert torch.equal(topology.polygon_vertices, full_prior.topology.polygon_vertices[:n])
    assert torch.equal(topology.uvs[topology.polygon_uvs],
                       full_prior.topology.uvs[full_prior.topology.polygon_uvs[:n]])


@pytest.mark.parametrize("k", [0, 1, 57, 99])
def test_identity_at_one_reproduces_its_obj(full_prior, facekit_dir, k):
    vertices_ict = world_to_ict(full_prior.vertices(_unit(k))[0].double().numpy())
    expected = obj_vertices(facekit_dir / f"identity{k:03d}.obj")
    assert np.abs(vertices_ict - expected).max() < 1e-4  # centimetres, the files' own units


def test_zero_coefficients_give_the_neutral_mesh(face_prior, facekit_dir):
    vertices_ict = world_to_ict(face_prior.vertices(torch.zeros(1, 100))[0].double().numpy())
    expected = obj_vertices(facekit_dir / "generic_neutral_mesh.obj")[:11248]
    assert np.abs(vertices_ict - expected).max() < 1e-4


@pytest.mark.parametrize("name", ["jawOpen", "eyeBlink_L", "mouthSmile_R", "PupilDilate_L"])
def test_expression_target_on_the_neutral_reproduces_its_obj(full_prior, facekit_dir, name):
    topology = full_prior.topology
    e = topology.expression_names.index(name)
    vertices = full_prior.vertices(torch.zeros(1, 100))[0] + topology.expression_deltas[e]
    expected = obj_vertices(facekit_dir / f"{name}.obj")
    assert np.abs(world_to_ict(vertices.double().numpy()) - expected).max() < 1e-4


def test_ict_names_are_the_53_listed_shapes_then_the_4_unlisted_ones(full_prior, facekit_dir):
    listed = json.loads((facekit_dir / "vertex_indices.json").read_text())["expressions"]
    topology = full_prior.topology
    unlisted = ["cheekRaiser_L", "cheekRaiser_R", "PupilDilate_L", "PupilDilate_R"]
    assert list(topology.expression_names) == listed + unlisted and len(listed) == 53
    assert topology.expression_deltas.shape == (57, 26719, 3)
    jaw = topology.expression_deltas[topology.expression_names.index("jawOpen")]
    assert float(jaw.norm(dim=1).max()) > 0.01  # the jaw drops by centimetres (metres here)


def test_polygons_and_uvs_are_the_published_ones(full_prior, facekit_dir):
    faces, face_uvs, uvs = obj_faces(facekit_dir / "generic_neutral_mesh.obj")
    topology = full_prior.topology
    assert topology.polygon_sizes.tolist() == [len(face) for face in faces]
    assert topology.polygon_vertices.tolist() == [v for face in faces for v in face]
    corner_uvs = uvs[[t for face in face_uvs for t in face]]
    assert np.allclose(topology.uvs[topology.polygon_uvs].numpy(), corner_uvs, atol=1e-6)
    first = topology.triangle_polygon == 0
    assert topology.triangles[first].tolist() == [[faces[0][0], faces[0][1], faces[0][2]],
                                                  [faces[0][0], faces[0][2], faces[0][3]]]


def test_world_frame_is_z_up_metres_facing_minus_y(face_prior):
    assert np.isclose(np.linalg.det(ICT_TO_WORLD_ROTATION), 1.0)
    vertices = face_prior.vertices(torch.zeros(1, 100))[0]
    nose = int(face_prior.topology.vertex_groups["nose_tip"])
    assert nose == 4841 and int(vertices[:, 1].argmin()) == nose  # the nose is the front-most point
    height = float(vertices[:, 2].max() - vertices[:, 2].min())
    assert 0.25 < height < 0.40  # a head and neck, in metres
    assert float(vertices[:, 2].max()) > float(vertices[nose, 2])  # the crown is above the nose
    triangles = face_prior.topology.triangles
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    normals = torch.linalg.cross(b - a, c - a)
    around_nose = (triangles == nose).any(dim=1)
    assert float(normals[around_nose].sum(0)[1]) < 0  # outward (counter-clockwise) at the nose: −y
    assert float(normals[int(a[:, 2].argmax())][2]) > 0  # and +z at the crown


def test_vertex_groups(face_prior, full_prior):
    groups = face_prior.topology.vertex_groups
    assert set(groups) == {"face", "head_neck", "nose_tip", "landmarks"}
    assert groups["nose_tip"].tolist() == [4841] and len(groups["landmarks"]) == 68
    assert len(groups["face"]) == 9409 and len(groups["head_neck"]) == 1839
    assert len(full_prior.topology.vertex_groups["teeth"]) == 4412


def test_coefficients_bounds_and_prompt(face_prior):
    lower, upper = face_prior.bounds
    assert face_prior.num_coefficients == 100
    assert torch.equal(lower, torch.full((100,), -6.0)) and torch.equal(upper, torch.full((100,), 6.0))
    prompt = face_prior.prompt_template.format(prompt="an old sailor")
    assert prompt == "portrait of an old sailor, shaved head"
    assert face_prior.name == "ictface" and face_prior.api_version == 1


def test_first_modes_are_sigma_scaled(full_prior):
    norms_cm = full_prior.model.basis.reshape(100, -1).norm(dim=1) * 100
    assert 60 < float(norms_cm[0]) < 63 and 1.0 < float(norms_cm[99]) < 1.1  # as published
    assert bool((norms_cm[:-1] >= norms_cm[1:]).all())


def test_vertices_are_differentiable(face_prior):
    coeffs = torch.zeros(1, 100, requires_grad=True)
    face_prior.vertices(coeffs)[0, 4841, 1].backward()
    assert torch.allclose(coeffs.grad[0], face_prior.model.basis[:, 4841, 1])


def test_submesh_choice_changes_only_what_is_kept(facekit_dir):
    prior = ICTFacePrior(ICTFacePrior.Config(path=str(facekit_dir), submeshes=["face", "teeth"]))
    assert prior.topology.num_vertices == 9409 + 4412
    assert prior.topology.num_quads + prior.topology.num_polygon_triangles == 9230 + 4490
    assert prior.topology.udim_tiles == [1001, 1004]
    assert set(prior.topology.vertex_groups) == {"face", "teeth", "nose_tip", "landmarks"}
