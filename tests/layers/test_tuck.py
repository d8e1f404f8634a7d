"""Pushing the visible skin under the cloth over it (morph.layers.tuck) and the geometry.tuck_skin key."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from morph.errors import ConfigError
from morph.layers import WORLD_FRAME, DressedPrior, dress, read_binding, wear_settings
from morph.layers.clearance import ring_pool
from morph.layers.tuck import SkinTuck
from morph.testing.tiny_layers import registered_tiny_layers, write_tiny_layers
from morph.testing.tiny_prior import TinyPrior


def _grid(nx: int, ny: int, step: float = 0.01, origin=(0.0, 0.0, 0.0), noise: float = 0.0, seed: int = 0):
    """(vertices [nx * ny, 3], quads [Q, 4], triangles [2Q, 3]): a sheet in a z = const plane, counter-clockwise
    seen from +z (normals +z)."""
    xs, ys = np.meshgrid(np.arange(nx) * step, np.arange(ny) * step, indexing="ij")
    vertices = np.stack([xs.ravel(), ys.ravel(), np.zeros(nx * ny)], axis=1) + np.asarray(origin)
    vertices[:, 2] += noise * np.random.default_rng(seed).standard_normal(nx * ny)
    index = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = index[:-1, :-1].ravel(), index[1:, :-1].ravel(), index[1:, 1:].ravel(), index[:-1, 1:].ravel()
    quads = np.stack([a, b, c, d], 1)
    triangles = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return torch.as_tensor(vertices), quads, torch.as_tensor(triangles)


def _tucked(skin, skin_triangles, cloth, cloth_triangles, depth=0.003, pool=None):
    tuck = SkinTuck(cloth, skin, skin_triangles, cloth_triangles, pool, depth)
    return tuck(skin[None], cloth[None])[0], tuck


def test_skin_under_a_cloth_sheet_goes_the_depth_below_it_and_skin_beside_it_stays():
    skin, _, skin_triangles = _grid(31, 21, step=0.005)  # x 0..15 cm, y 0..10 cm
    cloth, _, cloth_triangles = _grid(7, 11, origin=(0.0, 0.0, -0.002))  # x 0..6 cm, 2 mm under the skin
    tucked, tuck = _tucked(skin, skin_triangles, cloth, cloth_triangles)
    x = skin[:, 0]
    under = x <= 0.0601
    assert tucked[under, 2].max().item() == pytest.approx(-0.005, abs=1e-9)  # 3 mm below the cloth
    assert tucked[under, 2].min().item() == pytest.approx(-0.005, abs=1e-9)
    torch.testing.assert_close(tucked[:, :2], skin[:, :2])  # along the cloth's normal only
    beside = x >= 0.0699  # a cloth triangle past the hem (1 cm): not under the cloth, never moved
    torch.testing.assert_close(tucked[beside], skin[beside])
    assert (skin[tuck.skin_index, 0] <= 0.0651).all()  # the skin the cloth covers on the mean shape, with half a
    # triangle's slack at the hem (which a body elsewhere in the box grows under the cloth)


def test_skin_already_under_the_cloth_and_skin_far_outside_it_stay():
    skin, _, skin_triangles = _grid(7, 7)
    deep, _, cloth_triangles = _grid(7, 7, origin=(0.0, 0.0, 0.01))  # the cloth 1 cm over the skin
    torch.testing.assert_close(_tucked(skin, skin_triangles, deep, cloth_triangles)[0], skin)
    # 5 cm inside the skin: the skin is outside the garment there (beyond the 1.5 x 3 cm cap), not under it
    far, _, _ = _grid(7, 7, origin=(0.0, 0.0, -0.05))
    tuck = SkinTuck(far, skin, skin_triangles, cloth_triangles, None, 0.003, inner_m=0.01, reach_m=0.08)
    torch.testing.assert_close(tuck(skin[None], far[None])[0], skin)
    # 2 cm inside: within the cap, so pulled in the whole way
    near, _, _ = _grid(7, 7, origin=(0.0, 0.0, -0.02))
    tuck = SkinTuck(near, skin, skin_triangles, cloth_triangles, None, 0.003, inner_m=0.01, reach_m=0.08)
    assert tuck(skin[None], near[None])[0][:, 2].max().item() == pytest.approx(-0.023, abs=1e-9)


def test_a_lining_facing_inward_tucks_the_skin_the_same_way():
    skin, _, skin_triangles = _grid(7, 7)
    cloth, _, cloth_triangles = _grid(7, 7, origin=(0.0, 0.0, -0.002))
    flipped = cloth_triangles[:, [0, 2, 1]]  # clockwise: its normals point into the body
    tucked, tuck = _tucked(skin, skin_triangles, cloth, flipped)
    assert (tuck.orientation < 0).all()
    assert tucked[:, 2].max().item() == pytest.approx(-0.005, abs=1e-9)


def test_a_hand_beside_the_hip_is_not_pushed_in_by_the_skirt():
    hip, hip_quads, _ = _grid(11, 11)  # the hip: x, y 0..10 cm
    hand, hand_quads, _ = _grid(3, 3, origin=(0.08, 0.04, 0.004))  # a hand over the skirt's edge, 1 mm outside it
    skin = torch.cat([hip, hand])
    quads = np.concatenate([hip_quads, hand_quads + len(hip)])
    skin_triangles = torch.as_tensor(np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]))
    skirt, _, skirt_triangles = _grid(11, 11, origin=(0.0, 0.0, 0.003))  # lifted 3 mm off the hip
    # each skirt vertex is bound to the hip vertex under it (as a binding names three of the skin under it)
    anchors = np.repeat(np.arange(len(hip))[:, None], 3, axis=1)
    pool = ring_pool(anchors, np.full(len(quads), 4), quads.ravel(), len(skin), rings=3)
    hand_rows = slice(len(hip), len(skin))
    tucked, _ = _tucked(skin, skin_triangles, skirt, skirt_triangles, pool=pool)
    torch.testing.assert_close(tucked, skin)  # the hip is under the skirt already, the hand is not under it
    unpooled, _ = _tucked(skin, skin_triangles, skirt, skirt_triangles, pool=None)
    # the nearest cloth alone would push the hand down through the hip
    torch.testing.assert_close(unpooled[hand_rows, 2], torch.zeros(9, dtype=torch.float64))


def test_the_tuck_has_the_gradient_of_finite_differences():
    skin, _, skin_triangles = _grid(4, 4, noise=0.0005)
    cloth, _, cloth_triangles = _grid(3, 3, step=0.012, origin=(0.004, 0.005, -0.001), noise=0.0005, seed=1)
    tuck = SkinTuck(cloth, skin, skin_triangles, cloth_triangles, None, 0.003)
    body = skin[None].repeat(2, 1, 1).requires_grad_(True)  # batched
    layer = torch.stack([cloth, cloth + 0.0004]).requires_grad_(True)
    assert tuck(body, layer).shape == (2, len(skin), 3)
    assert torch.autograd.gradcheck(tuck, (body, layer), eps=1e-7, atol=1e-6)


@pytest.fixture(scope="module")
def layers(tmp_path_factory):
    return write_tiny_layers(tmp_path_factory.mktemp("layers"))


def test_tuck_off_or_no_clearance_leaves_the_body_rows_the_bare_bodys(layers):
    bindings = [read_binding(layers["apron"]), read_binding(layers["cap"])]
    coeffs = torch.tensor([[0.3, -0.2, 0.5, 0.1]])
    bare = TinyPrior()
    for dressed in (DressedPrior(TinyPrior(), bindings, WORLD_FRAME, clearances=[0.02, 0.02]),
                    DressedPrior(TinyPrior(), bindings, WORLD_FRAME, clearances=[0.0, 0.0], tuck_skin=True)):
        assert dressed.skin_tuck is None
        with torch.no_grad():
            torch.testing.assert_close(dressed.vertices(coeffs)[0, :9], bare.vertices(coeffs)[0], rtol=0, atol=0)
    tucked = DressedPrior(TinyPrior(), bindings, WORLD_FRAME, clearances=[0.02, 0.0], tuck_skin=True)
    apron = tucked.layer_fits[0].num_vertices
    assert tucked.skin_tuck is not None and tucked.skin_tuck.depth_m == 0.02
    assert int(tucked.skin_tuck.layer_triangles.max()) < apron  # only the lifted apron's cloth


def test_geometry_tuck_skin_is_read_checked_and_given_to_the_dressed_prior(tmp_path):
    assert wear_settings({"geometry": {}}).tuck_skin is True
    assert wear_settings({"geometry": {"tuck_skin": "false"}}).tuck_skin is False
    with pytest.raises(ConfigError, match=r"geometry.tuck_skin='sometimes': give true or false"):
        wear_settings({"geometry": {"tuck_skin": "sometimes"}})
    with registered_tiny_layers(tmp_path):
        on = dress(TinyPrior(), ["apron", "cap"], clearance=0.004)
        off = dress(TinyPrior(), ["apron", "cap"], clearance=0.004, tuck_skin=False)
    assert on.skin_tuck is not None and on.skin_tuck.depth_m == 0.004
    assert off.skin_tuck is None


def test_cloth_turned_away_from_the_skin_in_a_shape_pushes_nothing():
    skin, _, skin_triangles = _grid(7, 7)
    cloth, _, cloth_triangles = _grid(7, 7, origin=(0.0, 0.0, -0.002))
    tuck = SkinTuck(cloth, skin, skin_triangles, cloth_triangles, None, 0.003)
    # the same cloth stood on edge (a fold in a far corner of the box): its normals run along the skin
    turned = torch.stack([cloth[:, 0], torch.full_like(cloth[:, 1], 0.03), cloth[:, 1] - 0.03], dim=1)
    torch.testing.assert_close(tuck(skin[None], turned[None])[0], skin)
    assert tuck(skin[None], cloth[None])[0][:, 2].max().item() == pytest.approx(-0.005, abs=1e-9)
