"""Recomputed barycentrics are perspective-correct and interpolate attributes exactly."""

from __future__ import annotations

import torch

from morph.render.barycentrics import barycentrics, pixel_centers_ndc
from morph.render.interpolate import interpolate, to_image
from morph.testing.renderer import clip_from_ndc


def _slanted_triangle():
    clip = torch.cat([clip_from_ndc([[-0.9, -0.9]], 1.2), clip_from_ndc([[0.9, -0.7]], 4.0),
                      clip_from_ndc([[0.0, 0.9]], 2.5)])[None].double()
    return clip, torch.tensor([[0, 1, 2]])


def test_the_interpolated_3d_point_projects_onto_the_pixel_centre(renderer):
    clip, triangles = _slanted_triangle()
    fragments = barycentrics(clip, triangles, renderer.rasterize(clip, triangles, (32, 32)))
    assert fragments.bary.shape[1] == 3 and fragments.pixel.numel() > 100
    assert torch.allclose(fragments.bary.sum(1), torch.ones(1, dtype=torch.float64))
    assert (fragments.bary > -1e-9).all()
    point = fragments.bary @ clip[0]  # the 3D (homogeneous) point on the triangle
    x, y = pixel_centers_ndc(fragments.pixel, 32, 32, torch.float64)
    assert torch.allclose(point[:, 0] / point[:, 3], x) and torch.allclose(point[:, 1] / point[:, 3], y)


def test_barycentrics_differ_from_screen_space_ones_under_perspective(renderer):
    clip, triangles = _slanted_triangle()
    fragments = barycentrics(clip, triangles, renderer.rasterize(clip, triangles, (32, 32)))
    screen = fragments.bary / clip[0, :, 3]
    screen = screen / screen.sum(1, keepdim=True)  # what an affine (non-corrected) rasterizer reports
    assert (screen - fragments.bary).abs().max() > 0.1


def test_interpolate_and_to_image_lay_attributes_out_per_pixel(renderer):
    clip, triangles = _slanted_triangle()
    fragments = barycentrics(clip, triangles, renderer.rasterize(clip, triangles, (16, 16)))
    corner_colors = torch.eye(3, dtype=torch.float64)
    values = interpolate(corner_colors, fragments)
    assert torch.allclose(values, fragments.bary)
    image = to_image(values, fragments, background=torch.tensor([0.5, 0.5, 0.5], dtype=torch.float64))
    assert image.shape == (1, 3, 16, 16)
    covered = torch.zeros(256, dtype=torch.bool)
    covered[fragments.pixel] = True
    assert (image[0].reshape(3, -1)[:, ~covered] == 0.5).all()
    per_view = interpolate(corner_colors[None].expand(1, 3, 3), fragments)
    assert torch.allclose(per_view, values)
