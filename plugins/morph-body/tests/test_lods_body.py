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


def test_proxy741_carries_the_bodys_arkit_expressions_into_valid_files(lod, small_body_prior, tmp_path):
    from morph.io.gltf import read_glb
    from morph.run.lod_outputs import prepare_lods, write_lods
    from morph.export.usd_check import validate_usd
    from morph.testing.validators import assert_valid_gltf

    names = small_body_prior.topology.expression_names
    assert len(names) == 52 and lod.topology.expression_names == names
    jaw = names.index("jawOpen")
    body_jaw = small_body_prior.topology.expression_deltas[jaw].norm(dim=1)
    proxy_jaw = lod.topology.expression_deltas[jaw].norm(dim=1)
    # the proxy's chin follows the body's: it moves about as far, and only where the body moves
    assert 0.5 * float(body_jaw.max()) < float(proxy_jaw.max()) <= 1.01 * float(body_jaw.max())
    assert int((proxy_jaw > 1e-4).sum()) < 0.2 * lod.topology.num_vertices
    [prepared] = prepare_lods(small_body_prior, small_body_prior.bounds[1] * 0.3,
                              {"export": {"lods": ["proxy741"]}}, "A", None, None, None, None)
    paths, _ = write_lods(tmp_path, [prepared], small_body_prior.name)
    glb = next(path for path in paths if path.suffix == ".glb")
    assert read_glb(glb).target_names == list(names)
    assert_valid_gltf(glb)
    assert validate_usd(next(path for path in paths if path.suffix == ".usdc")) == []
