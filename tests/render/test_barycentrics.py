"""Recomputed barycentrics are perspective-correct and interpolate attributes exactly."""

from __future__ import annotations

import pytest
import torch

from morph import kernels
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


def _probe_fragments(renderer, dtype=torch.float32, size=(40, 48)):
    from morph.render.cameras import normalization, normalize_vertices, orbit_cameras, project_to_clip
    from morph.render.meshes import probe_mesh

    verts, topology = probe_mesh(3, 2)
    center, scale = normalization(verts)
    cameras = orbit_cameras([10.0, 200.0], 10.0, 40.0, 1.6)
    clip = project_to_clip(normalize_vertices(verts, center, scale), cameras.world_to_clip).to(dtype)
    raster = renderer.rasterize(clip.float(), topology.triangles, size, cull_backfaces=True)
    return clip.requires_grad_(True), verts.to(dtype).requires_grad_(True), topology.triangles, raster


@pytest.mark.skipif(not kernels.available("cpu"), reason="numba is not installed")
def test_the_compiled_kernels_match_the_torch_formulas_and_their_gradients(renderer):
    clip, verts, triangles, raster = _probe_fragments(renderer)
    attributes = torch.cat([verts, verts.detach() ** 2], dim=1).requires_grad_(True)  # [N, 6]
    weights = torch.randn(4000, 6, generator=torch.Generator().manual_seed(1))

    def run():
        fragments = barycentrics(clip, triangles, raster)
        values = interpolate(attributes, fragments)
        loss = (values * weights[:values.shape[0]]).sum() + (fragments.bary ** 2).sum()
        return (fragments.bary, values, *torch.autograd.grad(loss, (clip, attributes)))

    compiled, compiled_fragments = run(), barycentrics(clip, triangles, raster)
    with kernels.torch_formulations():
        reference, reference_fragments = run(), barycentrics(clip, triangles, raster)
    for name in ("pixel", "view", "triangle", "corners"):  # the same covered pixels, in the same order
        assert torch.equal(getattr(compiled_fragments, name), getattr(reference_fragments, name)), name
    assert compiled[0].shape[0] > 300
    for ours, theirs, name in zip(compiled, reference, ("bary", "values", "d clip", "d attributes")):
        assert torch.allclose(ours, theirs, rtol=1e-4, atol=1e-5 * theirs.abs().max().item()), name


@pytest.mark.skipif(not kernels.available("cpu"), reason="numba is not installed")
def test_the_compiled_kernels_pass_gradcheck_in_float64(renderer):
    clip, triangles = _slanted_triangle()
    clip = torch.cat([clip, clip * 1.1]).requires_grad_(True)  # two views
    raster = renderer.rasterize(clip.detach().float(), triangles, (12, 12))
    per_view = torch.rand(2, 3, 4, dtype=torch.float64, generator=torch.Generator().manual_seed(0))

    def pipeline(clip, per_view):
        fragments = barycentrics(clip, triangles, raster)
        assert kernels.resolve("interpolate", clip.device, clip.dtype) == "cpu"  # the compiled path is the one checked
        rows = fragments.view[:, None] * per_view.shape[1] + fragments.corners  # what interpolate hands the op
        assert kernels.implementation("interpolate", per_view.reshape(-1, 4), rows, fragments.bary) \
            is kernels.kernel("interpolate").cpu  # and it serves these arguments
        return interpolate(per_view, fragments)

    assert torch.autograd.gradcheck(pipeline, (clip, per_view.requires_grad_(True)), eps=1e-6, atol=1e-6)
