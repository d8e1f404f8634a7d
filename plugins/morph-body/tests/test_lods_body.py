"""A level of detail of the body prior: MakeHuman's ``proxy741`` (real files: $MORPH_MAKEHUMAN_ASSETS)."""

from __future__ import annotations


import numpy as np
import pytest
import torch

from morph_body.testing import require_makehuman_assets

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def lod(small_body_prior):
    require_makehuman_assets()
    from morph.layers.lod import build_lods

    [built] = build_lods(["proxy741"], small_body_prior)
    return built


def test_proxy741_has_the_files_counts_and_a_full_skin(lod, small_body_prior):
    # the file's description: "Minimal poly character (741 vertices, 730 FACES)"
    assert (lod.topology.num_vertices, lod.topology.polygon_sizes.numel()) == (741, 730)
    torch.testing.assert_close(lod.topology.skin_weights.sum(dim=1), torch.ones(lod.topology.num_vertices))
    assert lod.topology.joint_names == small_body_prior.topology.joint_names
    assert lod.topology.udim_tiles == [1001]


def test_proxy741_sits_on_the_body_at_two_shapes(lod, small_body_prior):
    coeffs = torch.stack([small_body_prior.bounds[0] * 0.8, small_body_prior.bounds[1] * 0.8])
    with torch.no_grad():
        for body, proxy in zip(small_body_prior.vertices(coeffs), lod.vertices(coeffs)):
            distance = torch.cdist(proxy.double(), body.double()).min(dim=1).values
            assert float(distance.max()) < 0.05  # within a few cm of the skin everywhere (measured: 1.8 and 3.5 cm)
            assert float(distance.median()) < 0.01  # and mostly on it (measured: 4 and 5 mm)


def test_proxy741_in_a_t_rest_keeps_the_bodys_skeleton(lod, small_body_prior):
    from morph.animation.asset import asset_at_rest

    coefficients = small_body_prior.bounds[1] * 0.3
    body = asset_at_rest(small_body_prior, coefficients, "T", "body")
    proxy = asset_at_rest(lod, coefficients, "T", "body")
    assert np.allclose(proxy.joints, body.joints, atol=1e-5)
    distance = torch.cdist(torch.as_tensor(proxy.vertices), torch.as_tensor(body.vertices)).min(dim=1).values
    assert float(distance.max()) < 0.06  # the re-bound proxy follows the re-bound body
