"""render_views: images, compositing, albedo kinds, gradients, normalisation, errors."""

from __future__ import annotations

import pytest
import torch

from morph import kernels
from morph.kernels import upsample_background

from morph.errors import InvalidMeshError, TopologyMismatchError
from morph.render import FieldConfig
from morph.render.bake import bake_textures
from morph.render.cameras import orbit_cameras
from morph.render.field import AlbedoField, BackgroundField
from morph.render.pipeline import TextureAlbedo, render_views
from morph.render.shading import PointLights

FOUR = orbit_cameras([0.0, 90.0, 180.0, 270.0], 10.0, 35.0, 1.8)


def position_colour(points):
    return (points + 0.5).clamp(0, 1)


def test_outputs_have_documented_shapes_and_ranges(renderer, small_mesh):
    verts, topology = small_mesh
    views = render_views(verts, topology, FOUR, renderer, (40, 32), albedo=position_colour)
    assert views.rgb.shape == (4, 3, 40, 32) and views.alpha.shape == (4, 1, 40, 32)
    assert views.mask.shape == (4, 1, 40, 32) and views.mask.dtype == torch.bool
    assert views.depth.shape == (4, 1, 40, 32)
    assert 0 <= views.rgb.min() and views.rgb.max() <= 1 and 0 <= views.alpha.min() and views.alpha.max() <= 1
    assert torch.equal(views.mask[:, 0], views.raster.mask)
    assert (views.alpha[views.mask] > 0.49).all() and (views.alpha[~views.mask] < 0.51).all()


def test_background_colour_fills_uncovered_pixels(renderer, small_mesh):
    verts, topology = small_mesh
    color = torch.tensor([0.1, 0.6, 0.3])
    views = render_views(verts, topology, FOUR, renderer, (32, 32), background=color, antialias=False)
    outside = views.rgb.permute(1, 0, 2, 3)[:, ~views.mask[:, 0]]  # [3, uncovered pixels]
    assert outside.shape[1] > 0 and torch.allclose(outside, color[:, None].expand_as(outside))


def test_textureless_renders_grey_shading_and_albedo_tints_it(renderer, small_mesh):
    verts, topology = small_mesh
    red = torch.tensor([1.0, 0.0, 0.0]).expand(topology.num_vertices, 3)
    shaded = render_views(verts, topology, FOUR, renderer, (32, 32), albedo=red, antialias=False)
    grey = render_views(verts, topology, FOUR, renderer, (32, 32), albedo=red, textureless=True, antialias=False)
    inside = shaded.mask[:, 0]
    assert torch.allclose(grey.rgb[:, 0][inside], grey.rgb[:, 1][inside]) and grey.textureless
    assert (shaded.rgb[:, 1][inside] == 0).all() and torch.allclose(shaded.rgb[:, 0][inside], grey.rgb[:, 0][inside])


def test_the_light_position_changes_the_shading(renderer, small_mesh):
    verts, topology = small_mesh
    cameras = orbit_cameras([0.0], 0.0, 35.0, 1.8)
    left = PointLights(position=torch.tensor([[-3.0, -1.0, 0.0]]), ambient=0.1, diffuse=0.9)
    right = PointLights(position=torch.tensor([[3.0, -1.0, 0.0]]), ambient=0.1, diffuse=0.9)
    lit_left = render_views(verts, topology, cameras, renderer, (48, 48), light=left).rgb[0, 0]
    lit_right = render_views(verts, topology, cameras, renderer, (48, 48), light=right).rgb[0, 0]
    body = lit_left[20:40]  # torso rows; image x grows with world +x at azimuth 0
    assert body[:, :24].sum() > body[:, 24:].sum() and lit_right[20:40, 24:].sum() > lit_right[20:40, :24].sum()


def test_rendering_follows_the_shape_not_its_placement(renderer, small_mesh):
    verts, topology = small_mesh
    moved = verts * 3.0 + torch.tensor([5.0, -2.0, 1.0])
    first = render_views(verts, topology, FOUR, renderer, (32, 32), albedo=position_colour)
    second = render_views(moved, topology, FOUR, renderer, (32, 32), albedo=position_colour)
    assert (first.rgb - second.rgb).abs().max() < 1e-4


def test_gradients_reach_vertices_albedo_and_background_fields(renderer, small_mesh):
    verts, topology = small_mesh
    verts = verts.clone().requires_grad_(True)
    albedo, background = AlbedoField(FieldConfig(log2_table_size=12)), BackgroundField(FieldConfig())
    views = render_views(verts, topology, FOUR, renderer, (32, 32), albedo=albedo, background=background)
    views.rgb.mean().backward()
    for name, tensor in [("vertices", verts), ("encoding", albedo.encoding.table),
                         ("albedo mlp", albedo.mlp[0].weight), ("background mlp", background.mlp[0].weight)]:
        assert tensor.grad is not None and tensor.grad.abs().sum() > 0, name


def test_per_view_vertices_render_each_view_its_own_shape(renderer, small_mesh):
    verts, topology = small_mesh
    stretched = verts * torch.tensor([2.0, 1.0, 1.0])
    per_view = render_views(torch.stack([verts, stretched, verts, stretched]), topology, FOUR, renderer, (32, 32))
    shared = render_views(verts, topology, FOUR, renderer, (32, 32))
    assert torch.allclose(per_view.rgb[0], shared.rgb[0], atol=1e-5)
    assert not torch.allclose(per_view.rgb[1], shared.rgb[1], atol=1e-2)
    assert per_view.object_center.shape == (4, 3)


def test_baked_textures_render_like_the_field(renderer, small_mesh):
    verts, topology = small_mesh
    textures = bake_textures(topology, verts, position_colour, 512, renderer)
    from_field = render_views(verts, topology, FOUR, renderer, (48, 48), albedo=position_colour)
    from_textures = render_views(verts, topology, FOUR, renderer, (48, 48),
                                 albedo=TextureAlbedo.from_topology(topology, textures))
    inside = from_field.mask.expand(-1, 3, -1, -1)
    assert (from_field.rgb - from_textures.rgb)[inside].abs().mean() < 0.01


def test_mismatched_inputs_raise_clear_errors(renderer, small_mesh):
    verts, topology = small_mesh
    with pytest.raises(TopologyMismatchError, match="vertices given for a topology of"):
        render_views(verts[:-1], topology, FOUR, renderer, (16, 16))
    with pytest.raises(InvalidMeshError, match="2 vertex sets for 4 cameras"):
        render_views(torch.stack([verts, verts]), topology, FOUR, renderer, (16, 16))
    with pytest.raises(InvalidMeshError, match="NaN"):
        render_views(torch.full_like(verts, float("nan")), topology, FOUR, renderer, (16, 16))


def test_background_field_on_the_coarse_grid_matches_the_exact_one(renderer, small_mesh):
    """Above 64 px the background field is evaluated on a coarser grid; it must look the same."""
    import morph.render.pipeline as frame

    verts, topology = small_mesh
    torch.manual_seed(3)
    background = BackgroundField(FieldConfig())
    with torch.no_grad():
        for layer in background.mlp:
            if isinstance(layer, torch.nn.Linear):
                layer.weight.mul_(3.0)  # a livelier background than the initialisation
        coarse = render_views(verts, topology, FOUR, renderer, (256, 256), background=background).rgb
        grid, frame.BACKGROUND_GRID = frame.BACKGROUND_GRID, 4096
        try:
            exact = render_views(verts, topology, FOUR, renderer, (256, 256), background=background).rgb
        finally:
            frame.BACKGROUND_GRID = grid
    assert (coarse - exact).abs().max() < 1 / 255
    assert exact.std() > 0.01  # the comparison is not between two flat images


@pytest.mark.skipif(not kernels.available("cpu"), reason="numba is not installed")
@pytest.mark.parametrize("size", [(256, 256), (192, 128), (64, 64)])
def test_the_compiled_upsampling_is_torchs_bilinear_with_its_gradient(size):
    grid = torch.rand(2, 32, 32, 3, generator=torch.Generator().manual_seed(0)).requires_grad_(True)
    weights = torch.rand(2, *size, 3, generator=torch.Generator().manual_seed(1))
    ours = upsample_background.upsample_bilinear(grid, *size, threads=2)
    theirs = torch.nn.functional.interpolate(grid.permute(0, 3, 1, 2), size=size, mode="bilinear",
                                             align_corners=False).permute(0, 2, 3, 1)
    assert ours.shape == (2, *size, 3) and torch.allclose(ours, theirs, atol=1e-6)
    grad_ours, = torch.autograd.grad((ours * weights).sum(), grid)
    grad_theirs, = torch.autograd.grad((theirs * weights).sum(), grid)
    assert torch.allclose(grad_ours, grad_theirs, rtol=1e-5, atol=1e-5)


@pytest.mark.skipif(not kernels.available("cpu"), reason="numba is not installed")
@pytest.mark.parametrize("backdrop", ["field", "colour", "white"])
def test_the_compiled_compositing_matches_the_torch_one_with_gradients(renderer, small_mesh, backdrop):
    verts, topology = small_mesh
    verts = verts.clone().requires_grad_(True)
    torch.manual_seed(4)
    albedo = AlbedoField(FieldConfig(log2_table_size=12))
    field = BackgroundField(FieldConfig())
    colour = torch.tensor([0.2, 0.5, 0.9], requires_grad=True)
    background = {"field": field, "colour": colour, "white": None}[backdrop]
    weights = torch.rand(4, 4, 48, 48, generator=torch.Generator().manual_seed(0))
    parameters = [verts, *albedo.mlp.parameters(), *(field.mlp.parameters() if backdrop == "field" else [])]
    parameters += [colour] if backdrop == "colour" else []

    def run():
        views = render_views(verts, topology, FOUR, renderer, (48, 48), albedo=albedo, background=background)
        loss = (views.rgb * weights[:, :3]).sum() + (views.alpha * weights[:, 3:]).sum()
        return (views.rgb, views.alpha, *torch.autograd.grad(loss, parameters))

    compiled = run()
    with kernels.torch_formulations():
        reference = run()
    assert ((compiled[1] > 0) & (compiled[1] < 1)).any()  # silhouette pairs were blended
    for k, (ours, theirs) in enumerate(zip(compiled, reference)):
        assert ours.shape == theirs.shape and ours.is_contiguous()
        assert torch.allclose(ours, theirs, rtol=1e-4, atol=1e-5 * theirs.abs().max().item() + 1e-7), k
