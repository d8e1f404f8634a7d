"""UV-space baking: one texture per UDIM tile, the field's values on the mesh, dilated islands."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from morph.errors import InvalidMeshError
from morph.render.bake import bake_textures, dilate


def test_one_uint8_image_per_udim_tile(renderer, small_mesh):
    verts, topology = small_mesh
    textures = bake_textures(topology, verts, lambda p: (p + 0.5).clamp(0, 1), 64, renderer)
    assert sorted(textures) == [1001, 1002]
    assert all(image.shape == (64, 64, 3) and image.dtype == np.uint8 for image in textures.values())


def test_islands_are_dilated_and_the_rest_gets_the_tile_mean(renderer, small_mesh):
    verts, topology = small_mesh
    constant = lambda p: torch.tensor([0.2, 0.4, 0.8]).expand(p.shape[0], 3)  # noqa: E731
    textures = bake_textures(topology, verts, constant, 128, renderer, padding=2)
    expected = np.round(np.array([0.2, 0.4, 0.8]) * 255)
    for image in textures.values():
        assert np.abs(image.reshape(-1, 3) - expected).max() <= 1  # no black seams or gaps


def test_dilation_grows_by_the_padding():
    image = torch.zeros(9, 9, 3)
    filled = torch.zeros(9, 9, dtype=torch.bool)
    image[4, 4], filled[4, 4] = torch.tensor([1.0, 0.5, 0.0]), True
    grown, grown_filled = dilate(image, filled, 2)
    assert grown_filled.sum() == 25 and torch.allclose(grown[2, 2], torch.tensor([1.0, 0.5, 0.0]))
    assert not grown_filled[1, 1]


def test_baking_needs_one_shape_of_the_topology(renderer, small_mesh):
    verts, topology = small_mesh
    with pytest.raises(InvalidMeshError, match="needs \\[N, 3\\] vertices"):
        bake_textures(topology, verts[None], lambda p: p, 32, renderer)


def test_a_mesh_baked_in_another_meshs_frame_reads_the_field_where_that_mesh_puts_it(renderer, small_mesh):
    from morph.render.cameras import normalization

    verts, topology = small_mesh
    position = lambda p: (p + 0.5).clamp(0, 1)  # noqa: E731  (colour = normalised position)
    shrunk = verts * 0.5  # the same surface, half as big (a stand-in mesh inside the full one)
    full = bake_textures(topology, verts, position, 64, renderer)
    assert all(np.abs(bake_textures(topology, shrunk, position, 64, renderer)[t].astype(int) - full[t]).max() <= 1
               for t in full)  # in its own frame a scaled copy reads the same colours
    (center, scale), (own_center, own_scale) = normalization(verts), normalization(shrunk)
    in_full_frame = bake_textures(topology, shrunk, position, 64, renderer, frame=(center, scale))
    # the same as querying the field in the full mesh's frame by hand
    by_hand = bake_textures(topology, shrunk, lambda p: position((p * own_scale + own_center - center) / scale),
                            64, renderer)
    assert all(np.abs(in_full_frame[t].astype(int) - by_hand[t]).max() <= 1 for t in full)
    assert max(np.abs(in_full_frame[t].astype(int) - full[t]).max() for t in full) > 40
