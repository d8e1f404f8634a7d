"""hm08's helper vertices through the body prior's whole shape space: the template order, the unchanged
body, the exact PCA against anny's full topology, and a helper-bound asset fitted on the mean and the box
corners.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from morph.prior import project_shapes
from morph_body.prior import BodyPrior
from morph_body.testing import SMALL

HM08_VERTICES = 19158
BODY_VERTICES = 13718
#: a helper-bound eyelash strip and a suit bound to the tights and skirt helpers
EYELASHES = "base/eyelashes/eyelashes01/eyelashes01.mhclo"
SUIT = "base/clothes/female_casualsuit01/female_casualsuit01.mhclo"


def _direct(model, indices, seed: int = 0) -> torch.Tensor:
    """[B, V, 3] anny ``model``'s rest vertices for sample ``indices`` of ``seed``, lowest body point on z = 0."""
    from morph_body.sampler import anny_model, sample_parameters

    body_rows = anny_model("anny").base_mesh_vertex_indices.long()
    params = [sample_parameters(i, seed, model.phenotype_labels, model.local_change_labels) for i in indices]
    with torch.no_grad():
        rest = model(phenotype_kwargs=torch.as_tensor(np.stack([p for p, _ in params]), dtype=model.dtype),
                     local_changes_kwargs=torch.as_tensor(np.stack([c for _, c in params]), dtype=model.dtype)
                     )["rest_vertices"].double()
    on_body = rest if rest.shape[1] == body_rows.numel() else rest[:, body_rows]
    rest[..., 2] -= on_body[..., 2].min(dim=1).values[:, None]
    return rest


def test_the_full_topology_is_hm08_in_base_obj_order():
    from morph_body.assets_check import base_mesh_vertices
    from morph_body.sampler import anny_full_model, anny_model, template_rows

    full = anny_full_model("anny")
    base = torch.as_tensor(base_mesh_vertices())
    assert full.template_vertices.shape == (HM08_VERTICES, 3)
    assert float((full.template_vertices.double() - base).abs().max()) < 1e-6  # metres
    rows = template_rows(anny_model("anny"), full)
    assert (rows.body.numel(), rows.helpers.numel()) == (BODY_VERTICES, HM08_VERTICES - BODY_VERTICES)
    assert sorted(rows.template_map.tolist()) == list(range(HM08_VERTICES))  # a permutation
    assert set(rows.helpers.tolist()) >= set(range(15328, 18002))  # helper-tights (the data README's numbering)


def test_a_model_without_the_helpers_is_refused_as_the_full_topology():
    from morph.errors import TopologyMismatchError
    from morph_body.sampler import anny_model, template_rows

    with pytest.raises(TopologyMismatchError, match=r"13718 vertices\) is not hm08's base.obj \(19158\).*anny=="):
        template_rows(anny_model("anny"), anny_model("anny"))


def test_the_sampler_keeps_the_body_it_gave_before_helpers():
    from morph_body.sampler import anny_model, sample_shapes

    shapes = sample_shapes(3, seed=2)
    before = _direct(anny_model("anny"), range(3), seed=2)  # the anny-quads model alone, as the sampler was
    assert shapes.vertices.shape == (3, BODY_VERTICES, 3) and shapes.helpers.shape == (3, 5440, 3)
    torch.testing.assert_close(shapes.vertices, before, rtol=0, atol=1e-6)
    assert float(shapes.vertices[..., 2].min(dim=1).values.abs().max()) < 1e-9  # the feet, not a helper, on z = 0
    assert float(shapes.helpers[..., 2].min()) < -1e-3  # some helper geometry hangs below the feet
    assert shapes.metadata["template"] == "hm08" and shapes.metadata["num_helpers"] == 5440


def test_template_vertices_have_every_hm08_row(small_body_prior):
    from morph.prior import describe_prior
    from morph_body.sampler import anny_model

    prior = small_body_prior
    coeffs = torch.zeros(2, prior.num_coefficients)
    assert prior.template_vertices(coeffs).shape == (2, HM08_VERTICES, 3)
    assert prior.num_template_vertices == HM08_VERTICES
    assert torch.equal(prior.template_body_index, anny_model("anny").base_mesh_vertex_indices.long())
    assert prior.model.metadata["template"] == "hm08" and prior.model.metadata["num_helpers"] == 5440
    info = describe_prior(prior)  # what `morph prior info body` prints
    assert (info["helpers"], info["template_vertices"], info["template"]) == (5440, HM08_VERTICES, "hm08")


@pytest.fixture(scope="module")
def exact_prior(body_cache_dir):
    """The 16 shapes of the quick build with K = M − 1 = 15: every training shape is in the span."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("MORPH_CACHE_DIR", str(body_cache_dir))
        return BodyPrior(BodyPrior.Config(num_shapes=SMALL["num_shapes"], num_components=SMALL["num_shapes"] - 1))


def test_exact_pca_gives_anny_full_topology_for_training_shapes(exact_prior):
    from morph_body.sampler import anny_full_model, anny_model

    training = [0, 7, 15]
    full = _direct(anny_full_model("anny"), training)  # [3, 19158, 3] in hm08 order
    coeffs = project_shapes(exact_prior.model, full[:, anny_model("anny").base_mesh_vertex_indices.long()].float())
    error = (exact_prior.template_vertices(coeffs).double() - full).norm(dim=-1)
    assert float(error.max()) < 1e-4  # metres: the helpers too, not only the body


@pytest.fixture
def assets_folder():
    from morph_body.makehuman_assets import ENV_VAR, locate_assets

    if not os.environ.get(ENV_VAR):
        pytest.skip(f"${ENV_VAR} is unset: unpack ../shared/data/makehuman-assets/makehuman-assets.tar.xz and point "
                    f"it at the folder (CI does)")
    return locate_assets()


def _distance_to_body_mm(layer: torch.Tensor, body: torch.Tensor) -> torch.Tensor:
    """[M] each layer vertex's distance to the nearest body vertex, millimetres (≥ the distance to the surface)."""
    return torch.cdist(layer.float(), body.float()).min(dim=1).values * 1e3


@pytest.mark.parametrize("asset, max_mm, median_mm", [(EYELASHES, 15.0, 5.0), (SUIT, 60.0, 25.0)])
def test_a_helper_bound_asset_dresses_the_mean_and_the_box_corners(small_body_prior, assets_folder, asset,
                                                                   max_mm, median_mm):
    from morph.layers import Y_UP_DECIMETRES, LayerFit, read_binding

    prior = small_body_prior
    binding = read_binding(assets_folder / asset)
    assert binding.max_template_index >= BODY_VERTICES  # it binds to helpers, not to the skin
    mean = torch.zeros(1, prior.num_coefficients)
    fit = LayerFit(binding, prior.template_vertices(mean)[0], Y_UP_DECIMETRES)
    lower, upper = prior.bounds
    for coeffs in (mean, lower[None], upper[None]):
        layer = fit(prior.template_vertices(coeffs))[0]
        assert bool(torch.isfinite(layer).all())
        distance = _distance_to_body_mm(layer, prior.vertices(coeffs)[0])
        # measured (16 shapes, K = 8): lashes max 7.5, median 1.8 mm; suit max 42, median 14 mm
        assert float(distance.max()) < max_mm and float(distance.median()) < median_mm


def test_the_mean_shapes_helpers_would_not_dress_a_corner(small_body_prior, assets_folder):
    """Why the helpers go through the PCA: the suit fitted to the corner body with the mean's helpers floats off it."""
    from morph.layers import Y_UP_DECIMETRES, LayerFit, read_binding

    prior = small_body_prior
    mean = prior.template_vertices(torch.zeros(1, prior.num_coefficients))
    corner = prior.bounds[0][None]
    fit = LayerFit(read_binding(assets_folder / SUIT), mean[0], Y_UP_DECIMETRES)
    body = prior.vertices(corner)
    stale = mean.clone()
    stale[:, prior.template_body_index] = body  # the corner's body, the mean's helpers
    carried = _distance_to_body_mm(fit(prior.template_vertices(corner))[0], body[0]).median()
    left_behind = _distance_to_body_mm(fit(stale)[0], body[0]).median()
    assert float(left_behind) > 3 * float(carried)  # measured 63 vs 9 mm
