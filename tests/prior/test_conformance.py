"""GeometricPriorTests passes on good priors and fails on priors that break the conventions."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from morph.prior import LinearModel, LinearPrior, build_linear_model, save_prior
from morph.testing import GeometricPriorTests
from morph.testing.tiny_prior import TinyPrior, make_tiny_linear_model
from morph.types import MeshTopology

from .conftest import RANK, house_shapes


class TestTinyPrior(GeometricPriorTests):
    plugin = TinyPrior


@pytest.fixture(scope="module")
def built_prior_file(tmp_path_factory):
    model = build_linear_model(house_shapes(), num_components=RANK, name="house")
    return save_prior(tmp_path_factory.mktemp("built") / "house.safetensors", model)


class TestBuiltPriorFile(GeometricPriorTests):
    """A prior made by the builder, read by the plain LinearPrior (Config.path)."""

    plugin = LinearPrior

    @pytest.fixture(scope="class")
    @classmethod
    def prior(cls, built_prior_file):
        return LinearPrior(LinearPrior.Config(path=str(built_prior_file)))


def _broken(**changes) -> LinearPrior:
    """The tiny prior with some of its model or topology replaced."""
    model = make_tiny_linear_model()
    topology_changes = {k: v for k, v in changes.items() if k in {f.name for f in dataclasses.fields(MeshTopology)}}
    model_changes = {k: v for k, v in changes.items() if k not in topology_changes}
    topology = dataclasses.replace(model.topology, **topology_changes)
    fields = {f.name: getattr(model, f.name) for f in dataclasses.fields(LinearModel)}
    fields.update(model_changes, topology=topology)
    return TinyPrior(model=LinearModel(**fields))


def _mean(prior) -> torch.Tensor:
    return prior.vertices(torch.zeros(1, prior.num_coefficients))[0]


def test_clockwise_triangles_fail_the_winding_check():
    topo = make_tiny_linear_model().topology
    prior = _broken(triangles=topo.triangles[:, [0, 2, 1]])
    with pytest.raises(AssertionError, match="counter-clockwise seen from outside"):
        GeometricPriorTests().test_world_frame(prior, _mean(prior))


def test_a_prior_facing_plus_y_fails_the_front_check():
    model = make_tiny_linear_model()
    front_corner = {"nose_tip": torch.tensor([4, 5])}  # top front corners of the house, y = −0.1
    facing_front = _broken(vertex_groups=front_corner)
    GeometricPriorTests().test_front_faces_minus_y(facing_front, _mean(facing_front))
    mirror = torch.tensor([-1.0, -1.0, 1.0])  # rotated 180° about z: the marked corner is now at the back
    facing_back = _broken(vertex_groups=front_corner, mean=model.mean * mirror, basis=model.basis * mirror)
    with pytest.raises(AssertionError, match="front must face −y"):
        GeometricPriorTests().test_front_faces_minus_y(facing_back, _mean(facing_back))


def test_a_y_up_prior_fails_the_upright_check():
    model = make_tiny_linear_model()
    y_up = model.mean[:, [0, 2, 1]] * torch.tensor([1.0, 1.0, -1.0])
    prior = _broken(mean=y_up, basis=model.basis[..., [0, 2, 1]])
    with pytest.raises(AssertionError, match="is the prior z-up"):
        GeometricPriorTests().test_world_frame(prior, _mean(prior))


def test_bounds_must_straddle_zero():
    prior = _broken(lower=torch.tensor([0.0, -1.5, -1.0, -3.0]))
    with pytest.raises(AssertionError, match="a < 0 < b"):
        GeometricPriorTests().test_bounds(prior)


def test_triangle_uvs_must_come_from_the_polygon():
    topo = make_tiny_linear_model().topology
    prior = _broken(triangle_uvs=torch.roll(topo.triangle_uvs, 1, dims=0))
    with pytest.raises(AssertionError, match="corner its polygon lacks"):
        GeometricPriorTests().test_triangles_come_from_their_polygons(prior)


def test_skin_weights_must_sum_to_one():
    topo = make_tiny_linear_model().topology
    prior = _broken(skin_weights=topo.skin_weights * 0.9)
    with pytest.raises(AssertionError, match="rows sum to 1"):
        GeometricPriorTests().test_skin_weights(prior)


def test_frozen_skeleton_fails():
    model = make_tiny_linear_model()
    prior = _broken(joint_basis=torch.zeros_like(model.joint_basis))
    with pytest.raises(AssertionError, match="do not move with the shape"):
        GeometricPriorTests().test_joints_follow_the_shape(prior, _mean(prior))
