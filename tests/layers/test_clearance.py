"""Lifting cloth off the visible skin under it (morph.layers.clearance) and the geometry.clearance key."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from morph.errors import ConfigError
from morph.layers import WORLD_FRAME, DressedPrior, dress, read_binding, wear_settings
from morph.layers.clearance import SkinClearance
from morph.testing.tiny_layers import registered_tiny_layers, write_tiny_layers
from morph.testing.tiny_prior import TinyPrior


def _skin_grid(size: int = 11, step: float = 0.01, noise: float = 0.0, seed: int = 0):
    """A square of skin in the z = 0 plane (1 cm spacing), counter-clockwise triangles: normals +z."""
    xs, ys = np.meshgrid(np.arange(size) * step, np.arange(size) * step, indexing="ij")
    vertices = np.stack([xs.ravel(), ys.ravel(), np.zeros(size * size)], axis=1)
    vertices[:, 2] += noise * np.random.default_rng(seed).standard_normal(size * size)
    index = np.arange(size * size).reshape(size, size)
    a, b, c, d = index[:-1, :-1].ravel(), index[1:, :-1].ravel(), index[1:, 1:].ravel(), index[:-1, 1:].ravel()
    triangles = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return torch.as_tensor(vertices), torch.as_tensor(triangles)


def test_cloth_under_or_on_the_skin_is_lifted_to_the_clearance_and_cloth_further_out_stays():
    skin, triangles = _skin_grid()
    cloth = torch.tensor([[0.05, 0.05, -0.002],   # under the skin: pokes through
                          [0.043, 0.052, 0.001],  # on it, between skin vertices
                          [0.05, 0.03, 0.01],     # 1 cm out: loose cloth
                          [0.30, 0.05, -0.002]],  # 25 cm beside the skin: nothing under it
                         dtype=torch.float64)
    clearance = SkinClearance(cloth, skin, triangles, clearance_m=0.003)
    lifted = clearance(skin[None], cloth[None])[0]
    assert lifted[0, 2].item() == pytest.approx(0.003, abs=1e-9)  # straight over a skin vertex: the whole lift
    assert 0.0025 < lifted[1, 2].item() <= 0.003 + 1e-9  # beside one: at least most of it
    torch.testing.assert_close(lifted[:, :2], cloth[:, :2])  # along the skin's normal only
    torch.testing.assert_close(lifted[2:], cloth[2:])
    assert clearance.layer_index.tolist() == [0, 1, 2]  # the far vertex has no skin to keep off


def test_a_hidden_region_pushes_nothing_and_zero_clearance_is_the_identity():
    skin, triangles = _skin_grid()
    visible = triangles[(skin[triangles][..., 0] < 0.045).all(dim=1)]  # the half x > 0.045 is hidden (deleted)
    cloth = torch.tensor([[0.02, 0.05, -0.001], [0.09, 0.05, -0.001]], dtype=torch.float64)
    lifted = SkinClearance(cloth, skin, visible, clearance_m=0.003)(skin[None], cloth[None])[0]
    assert lifted[0, 2].item() == pytest.approx(0.003)
    torch.testing.assert_close(lifted[1], cloth[1])  # 4.5 cm into the hole: no visible skin under it
    torch.testing.assert_close(SkinClearance(cloth, skin, triangles, 0.0)(skin[None], cloth[None])[0], cloth)


def test_the_lift_has_the_gradient_of_finite_differences():
    skin, triangles = _skin_grid(size=5, noise=0.0005)
    cloth = torch.tensor([[0.021, 0.019, 0.0004], [0.012, 0.028, -0.0011]], dtype=torch.float64)
    clearance = SkinClearance(cloth, skin, triangles, clearance_m=0.003)
    body = skin[None].clone().requires_grad_(True)
    layer = cloth[None].clone().requires_grad_(True)
    assert torch.autograd.gradcheck(clearance, (body, layer), eps=1e-7, atol=1e-6)


@pytest.fixture(scope="module")
def layers(tmp_path_factory):
    return write_tiny_layers(tmp_path_factory.mktemp("layers"))


def test_a_dressed_prior_lifts_only_the_layers_given_a_clearance(layers):
    bindings = [read_binding(layers["apron"]), read_binding(layers["cap"])]
    plain = DressedPrior(TinyPrior(), bindings, WORLD_FRAME)
    # the apron hangs 1 cm in front of the wall: 2 cm of clearance lifts it, the cap (0 here) stays
    lifted = DressedPrior(TinyPrior(), bindings, WORLD_FRAME, clearances=[0.02, 0.0])
    coeffs = torch.tensor([[0.3, -0.2, 0.5, 0.1]])
    with torch.no_grad():
        before, after = plain.vertices(coeffs)[0], lifted.vertices(coeffs)[0]
    apron = lifted.topology.vertex_groups["layer.apron"]
    cap = lifted.topology.vertex_groups["layer.cap"]
    torch.testing.assert_close(after[:9], before[:9])
    torch.testing.assert_close(after[cap], before[cap])
    moved = (after[apron] - before[apron]).norm(dim=1)
    assert moved.max().item() > 0.005 and moved.max().item() <= 0.0101
    with pytest.raises(Exception, match="2 clearances for 1 layers"):
        DressedPrior(TinyPrior(), bindings[:1], WORLD_FRAME, clearances=[0.0, 0.0])


def test_geometry_clearance_is_read_checked_and_given_to_the_lifted_slots(tmp_path):
    assert wear_settings({"geometry": {"clearance": 0.005}}).clearance == 0.005
    assert wear_settings({"geometry": {}}).clearance == 0.003  # the measured default
    for bad in (-0.001, 0.5, "thick"):
        with pytest.raises(ConfigError, match=rf"geometry.clearance={bad!r}.*metres from 0"):
            wear_settings({"geometry": {"clearance": bad}})
    with registered_tiny_layers(tmp_path):
        dressed = dress(TinyPrior(), ["apron", "cap"], clearance=0.004)
    assert [c is not None and c.clearance_m for c in dressed.clearances] == [0.004, 0.004]  # a suit and a hat


def test_the_pool_is_the_skin_within_rings_of_the_bound_vertices():
    from morph.layers.clearance import ring_pool

    # a strip of three quads: 0-1-2-3 along the bottom, 4-5-6-7 along the top
    sizes = np.array([4, 4, 4])
    corners = np.array([0, 1, 5, 4, 1, 2, 6, 5, 2, 3, 7, 6])
    one = ring_pool(np.array([[0, 0, 0], [2, 6, 2]]), sizes, corners, 8, rings=1)
    assert sorted(v for v in one[0].tolist() if v >= 0) == [0, 1, 4, 5]  # the first quad's corners
    assert sorted(v for v in one[1].tolist() if v >= 0) == [1, 2, 3, 5, 6, 7]
    two = ring_pool(np.array([[0, 0, 0]]), sizes, corners, 8, rings=2)
    assert sorted(v for v in two[0].tolist() if v >= 0) == [0, 1, 2, 4, 5, 6]
    # a layer vertex bound beside the hip takes no candidate from the hand hanging next to it
    skin, triangles = _skin_grid()
    cloth = torch.tensor([[0.05, 0.05, -0.001]], dtype=torch.float64)
    far_pool = torch.tensor([[0, 1, 2, -1]])  # the grid's corner: 5 cm away, beyond the 2 * 2.5 cm reach
    assert SkinClearance(cloth, skin, triangles, 0.003, pool=far_pool).layer_index.numel() == 0
