"""Ambient occlusion from the mesh's own geometry against cases with a known answer.

* A convex closed mesh hides the sky from none of its points: AO = 1.
* A floor at the foot of a tall wall sees the sky through half of its hemisphere; the
  cosine-weighted fraction is exactly 1/2 there, and rises towards 1 away from the wall.
"""

from __future__ import annotations

import pytest
import torch

from morph.config import default_plugin
from morph.errors import InvalidMeshError
from morph.render.meshes import icosphere
from morph.render.occlusion import fibonacci_directions, vertex_occlusion
from morph.testing.renderer import floor_and_wall


@pytest.fixture(scope="module")
def renderer():
    return default_plugin("renderer", "torch")


def test_a_convex_mesh_is_open_to_the_sky_everywhere(renderer):
    verts, faces = icosphere(3)
    # 256² maps: the normal offset is in map texels, so a coarse map tests the same self-shadowing margin
    occlusion = vertex_occlusion(verts * 0.3, faces, renderer, resolution=256)
    assert occlusion.shape == (len(verts),)
    assert float(occlusion.min()) > 0.97


def test_the_foot_of_a_wall_sees_half_the_sky_and_the_open_floor_nearly_all(renderer):
    verts, triangles, xs = floor_and_wall()
    occlusion = vertex_occlusion(verts, triangles, renderer)
    middle = len(xs) // 2  # the grid row at y = 0, away from the wall's ends
    along = occlusion[:len(xs) * len(xs)].reshape(len(xs), len(xs))[:, middle]
    assert abs(float(along[0]) - 0.5) < 0.06  # the cosine-weighted half of the hemisphere
    assert float(along[-1]) > 0.9  # 2 m away the 1 m wall covers little of the sky
    assert bool((along[1:] >= along[:-1] - 0.03).all())  # farther from the wall, more sky


def test_directions_are_unit_and_spread_over_the_sphere():
    directions = fibonacci_directions(128)
    assert torch.allclose(directions.norm(dim=1), torch.ones(128), atol=1e-6)
    assert abs(float(directions.mean(dim=0).norm())) < 0.02  # no side favoured
    assert int((directions[:, 2] > 0).sum()) == 64


def test_bad_vertices_are_refused_with_their_shape(renderer):
    with pytest.raises(InvalidMeshError, match=r"finite \[N, 3\] vertices; got \(4, 2\)"):
        vertex_occlusion(torch.zeros(4, 2), torch.zeros(1, 3, dtype=torch.int64), renderer)
