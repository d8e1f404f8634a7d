"""Template points carried through the PCA: helpers, the template map, the file, the gradient."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from safetensors.torch import load_file, save_file

from morph.errors import InvalidMeshError, PriorFileError
from morph.prior import (LinearPrior, ShapeSet, build_linear_model, load_prior, prior_info, project_shapes,
                         save_prior)

from .conftest import RANK, house_shapes

NUM_HELPERS = 4


def with_helpers(shapes: ShapeSet, linear: bool, seed: int = 3) -> ShapeSet:
    """``shapes`` plus NUM_HELPERS helper points and a shuffled template map over all N + H rows.

    ``linear``: the helpers are fixed affine combinations of the vertices (as MakeHuman's helper
    geometry follows its body), so any shape of the data's span has its helpers determined; otherwise
    they are independent random points per shape.
    """
    generator = torch.Generator().manual_seed(seed)
    count, num_vertices = shapes.vertices.shape[:2]
    if linear:
        mix = torch.rand(NUM_HELPERS, num_vertices, generator=generator, dtype=torch.float64)
        mix = 2 * mix / mix.sum(dim=1, keepdim=True) - 1 / num_vertices  # weights sum to 1, some negative
        helpers = torch.einsum("hn,mnc->mhc", mix, shapes.vertices) + torch.tensor([0.0, 0.1, 0.3])
    else:
        helpers = torch.randn(count, NUM_HELPERS, 3, generator=generator, dtype=torch.float64)
    template_map = torch.randperm(num_vertices + NUM_HELPERS, generator=generator)
    return dataclasses.replace(shapes, helpers=helpers, template_map=template_map)


def template_of(shapes: ShapeSet) -> torch.Tensor:
    """[M, T, 3] what template_vertices must give for the shapes themselves."""
    return torch.cat([shapes.vertices, shapes.helpers], dim=1)[:, shapes.template_map]


@pytest.mark.parametrize("basis, sigma_units", [("pca", False), ("pca", True), ("raw", False)])
def test_exact_basis_reproduces_the_helpers_of_every_shape(basis, sigma_units):
    shapes = with_helpers(house_shapes(num_shapes=7, rank=7), linear=False)  # 7 shapes span M − 1 = 6 directions
    model = build_linear_model(shapes, num_components=6, basis=basis, sigma_units=sigma_units)
    prior = LinearPrior(model=model)
    coeffs = project_shapes(model, shapes.vertices)
    template = prior.template_vertices(coeffs)
    assert template.shape == (7, 9 + NUM_HELPERS, 3) and prior.num_template_vertices == 9 + NUM_HELPERS
    torch.testing.assert_close(template.double(), template_of(shapes), rtol=0, atol=1e-5)


def test_helpers_that_follow_the_shape_are_right_for_new_shapes_of_the_span():
    training = with_helpers(house_shapes(seed=0), linear=True)
    unseen = with_helpers(house_shapes(seed=0, num_shapes=20), linear=True)  # a longer draw: 8 new shapes
    prior = LinearPrior(model=build_linear_model(training, num_components=RANK))
    coeffs = project_shapes(prior.model, unseen.vertices[12:])
    torch.testing.assert_close(prior.template_vertices(coeffs).double(), template_of(unseen)[12:], rtol=0, atol=1e-5)


def test_template_body_index_finds_each_vertex_in_the_template():
    shapes = with_helpers(house_shapes(), linear=True)
    prior = LinearPrior(model=build_linear_model(shapes, num_components=RANK))
    coeffs = torch.randn(3, RANK, generator=torch.Generator().manual_seed(1))
    index = prior.template_body_index
    assert index.dtype == torch.int64 and sorted(index.tolist()) != list(range(9))  # shuffled, not the identity
    torch.testing.assert_close(prior.template_vertices(coeffs)[:, index], prior.vertices(coeffs), rtol=0, atol=0)


def test_a_subset_map_leaves_the_vertices_it_omits_at_minus_one():
    shapes = house_shapes()
    helpers = torch.zeros(shapes.num_shapes, 1, 3, dtype=torch.float64)
    subset = dataclasses.replace(shapes, helpers=helpers, template_map=torch.tensor([9, 4, 0, 2]))
    prior = LinearPrior(model=build_linear_model(subset, num_components=RANK))
    assert prior.num_template_vertices == 4
    assert prior.template_body_index.tolist() == [2, -1, 3, -1, 1, -1, -1, -1, -1]


def test_save_load_keeps_the_helpers_and_info_counts_them(tmp_path):
    shapes = with_helpers(house_shapes(), linear=True)
    model = build_linear_model(shapes, num_components=RANK)
    path = save_prior(tmp_path / "helpers.safetensors", model)
    loaded = load_prior(path)
    for name in ("helper_mean", "helper_basis", "template_map"):
        assert torch.equal(getattr(loaded, name), getattr(model, name)), name
    coeffs = torch.randn(2, RANK, generator=torch.Generator().manual_seed(2))
    torch.testing.assert_close(LinearPrior(model=loaded).template_vertices(coeffs),
                               LinearPrior(model=model).template_vertices(coeffs), rtol=0, atol=1e-6)
    info = prior_info(str(path))
    assert (info["vertices"], info["helpers"], info["template_vertices"]) == (9, NUM_HELPERS, 9 + NUM_HELPERS)


def test_a_prior_without_helpers_has_its_mesh_as_template(tmp_path):
    model = build_linear_model(house_shapes(), num_components=RANK)
    loaded = load_prior(save_prior(tmp_path / "plain.safetensors", model))
    assert loaded.helper_mean is None and loaded.template_map is None
    prior = LinearPrior(model=loaded)
    coeffs = torch.randn(2, RANK, generator=torch.Generator().manual_seed(4))
    assert torch.equal(prior.template_vertices(coeffs), prior.vertices(coeffs))
    assert prior.num_template_vertices == 9 and prior.template_body_index.tolist() == list(range(9))
    assert prior_info(str(tmp_path / "plain.safetensors"))["helpers"] == 0


def test_template_vertices_gradient_matches_finite_differences():
    shapes = with_helpers(house_shapes(), linear=False)
    prior = LinearPrior(model=build_linear_model(shapes, num_components=RANK))
    weights = torch.randn(1, prior.num_template_vertices, 3, generator=torch.Generator().manual_seed(5))
    coeffs = torch.randn(1, RANK, generator=torch.Generator().manual_seed(6), requires_grad=True)
    loss = (prior.template_vertices(coeffs) * weights).sum()
    (gradient,) = torch.autograd.grad(loss, coeffs)
    step = 1e-2
    with torch.no_grad():
        numeric = torch.stack([((prior.template_vertices(coeffs + step * e)
                                 - prior.template_vertices(coeffs - step * e)) * weights).sum() / (2 * step)
                               for e in torch.eye(RANK)[:, None]])
    assert gradient.abs().min() > 0  # every component moves some template vertex
    torch.testing.assert_close(gradient[0], numeric, rtol=1e-3, atol=1e-4)


def test_to_moves_the_helper_tensors():
    shapes = with_helpers(house_shapes(), linear=True)
    prior = LinearPrior(model=build_linear_model(shapes, num_components=RANK)).to("meta")
    template = prior.template_vertices(torch.zeros(2, RANK, device="meta"))
    assert template.device.type == "meta" and template.shape == (2, 9 + NUM_HELPERS, 3)
    assert prior.template_body_index.device.type == "meta"


@pytest.mark.parametrize("change, message", [
    (dict(template_map=None), "give both"),
    (dict(helpers=None), "give both"),
    (dict(template_map=torch.arange(9 + NUM_HELPERS + 1)), "is not a row of cat(vertices, helpers)"),
    (dict(template_map=torch.tensor([0, 1, -2])), "template_map[2] = -2"),
    (dict(template_map=torch.arange(9 + NUM_HELPERS - 1)), "never names helper 3"),
    (dict(template_map=torch.arange(9 + NUM_HELPERS).int()), "int64"),
    (dict(helpers=torch.zeros(3, NUM_HELPERS, 3)), "M = 12 shapes"),
])
def test_a_bad_helper_set_is_refused_with_the_fix(change, message):
    shapes = dataclasses.replace(with_helpers(house_shapes(), linear=True), **change)
    with pytest.raises(InvalidMeshError) as error:
        build_linear_model(shapes, num_components=RANK)
    assert message in str(error.value)


def test_a_file_with_part_of_the_helper_tensors_is_damaged(tmp_path):
    model = build_linear_model(with_helpers(house_shapes(), linear=True), num_components=RANK)
    path = save_prior(tmp_path / "helpers.safetensors", model)
    from safetensors import safe_open

    with safe_open(str(path), framework="pt") as handle:
        header = handle.metadata()
    tensors = load_file(str(path))
    del tensors["template_map"]
    save_file(tensors, str(path), metadata=header)
    with pytest.raises(PriorFileError, match="lacks template_map.*rebuild"):
        load_prior(path)
