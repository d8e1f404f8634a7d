"""The body prior dressed in MakeHuman's eyebrows and fedora (real files: $MORPH_MAKEHUMAN_ASSETS)."""

from __future__ import annotations


import pytest
import torch

from morph_body.testing import require_makehuman_assets

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def dressed(small_body_prior):
    require_makehuman_assets()
    from morph.layers import dress

    return dress(small_body_prior, ["fedora", "eyebrow001"])


def test_the_body_wears_a_hat_and_brows_in_tiles_of_their_own(dressed, small_body_prior):
    topology = dressed.topology
    body = small_body_prior.topology
    assert topology.num_vertices == body.num_vertices + 634 + 124
    assert topology.polygon_sizes.numel() == body.polygon_sizes.numel() + 622 + 96  # neither hides the skin
    top = max(body.udim_tiles)
    assert dict(topology.tile_names) == {**{tile: "body" for tile in body.udim_tiles}, top + 1: "fedora",
                                         top + 2: "eyebrow001"}
    torch.testing.assert_close(topology.skin_weights.sum(dim=1), torch.ones(topology.num_vertices))
    assert topology.skin_weights.shape[1] == body.skin_weights.shape[1]


def test_the_hat_sits_on_the_head_and_the_brows_on_the_face(dressed, small_body_prior):
    coeffs = torch.stack([small_body_prior.bounds[0] * 0.8, torch.zeros_like(small_body_prior.bounds[0])])
    verts = dressed.vertices(coeffs)
    groups = dressed.topology.vertex_groups
    for shape in verts:
        body = shape[:small_body_prior.topology.num_vertices]
        head = body[groups["head"]]
        hat, brows = shape[groups["layer.fedora"]], shape[groups["layer.eyebrow001"]]
        assert hat[:, 2].max() > body[:, 2].max()  # the crown above the scalp
        assert hat[:, 2].min() > head[:, 2].min()  # the brim above the chin
        assert head[:, 2].min() < brows[:, 2].mean() < head[:, 2].max()
        assert brows[:, 1].mean() < head[:, 1].mean()  # on the front (−y) of the head
