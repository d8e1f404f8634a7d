"""Conformance suite for ``Renderer`` plugins: what the core's differentiable path relies on.

    from morph.testing import RendererTests

    class TestMyRenderer(RendererTests):
        plugin = MyRenderer
        config_overrides = {}

The suite checks the raster contract against geometry with known answers (pixel centres,
orientation, view depth, z-buffer order, culling, dropped triangles, views, determinism), then
runs the core's path on the plugin's rasters: a front camera sees the probe mesh's nose tip and a
back camera does not, a whole-mesh shift gets the exact area derivative from silhouette
antialiasing, barycentric and silhouette gradients match finite differences, and UV-space
baking reproduces a known field. A plugin whose system dependency is missing is skipped with
its own ``RendererUnavailableError`` message.
"""

from __future__ import annotations


import pytest
import torch

from ..errors import RendererUnavailableError
from ..render.antialias import half_edges, silhouette_antialias
from ..render.bake import bake_textures
from ..render.barycentrics import barycentrics
from ..render.cameras import FAR, NEAR, normalization, normalize_vertices, orbit_cameras, project_to_clip
from ..render.pipeline import render_views
from ..render.meshes import icosphere, probe_mesh
from ..types import RasterOutput
from .contract import PluginContractTests

__all__ = ["RendererTests", "clip_from_ndc", "floor_and_wall"]


def clip_from_ndc(xy_ndc, depth) -> torch.Tensor:
    """[K, 4] clip coordinates of NDC points at view depths (z from morph's perspective projection)."""
    xy = torch.as_tensor(xy_ndc, dtype=torch.float64).reshape(-1, 2)
    w = torch.as_tensor(depth, dtype=torch.float64).expand(xy.shape[0])
    z = -(FAR + NEAR) / (NEAR - FAR) * w + 2 * FAR * NEAR / (NEAR - FAR)
    return torch.cat([xy * w[:, None], z[:, None], w[:, None]], dim=1).float()


def floor_and_wall(columns: int = 11) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A 2 m × 2 m floor grid (normal +z) from x = 0.02 to 2.02 and a 1 m high wall on x = 0 (y in [−1, 1]);
    returns (verts [V, 3], triangles [F, 3], [columns] x of the floor's grid columns); world frame (z-up, metres).

    A scene with a known answer for occlusion and shadows: the floor's points at the wall see half of the sky."""
    xs = torch.linspace(0.02, 2.02, columns)
    ys = torch.linspace(-1.0, 1.0, columns)
    grid = torch.stack(torch.meshgrid(xs, ys, indexing="ij"), dim=-1).reshape(-1, 2)
    floor = torch.cat([grid, torch.zeros(len(grid), 1)], dim=1)
    triangles = []
    for i in range(columns - 1):
        for j in range(columns - 1):
            a, b, c, d = i * columns + j, (i + 1) * columns + j, (i + 1) * columns + j + 1, i * columns + j + 1
            triangles += [[a, b, c], [a, c, d]]
    wall = torch.tensor([[0.0, -1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 1.0], [0.0, -1.0, 1.0]])
    n = len(floor)
    triangles += [[n, n + 1, n + 2], [n, n + 2, n + 3]]
    return torch.cat([floor, wall]), torch.tensor(triangles), xs


def _pixel_centres(height: int, width: int) -> tuple[torch.Tensor, torch.Tensor]:
    """NDC x [H, W] and y [H, W] of the pixel centres (row 0 at the top)."""
    x = (2 * torch.arange(width, dtype=torch.float64) + 1) / width - 1
    y = 1 - (2 * torch.arange(height, dtype=torch.float64) + 1) / height
    return x[None, :].expand(height, width), y[:, None].expand(height, width)


def _front_view(mesh_subdivisions=(4, 3), azimuth=0.0, dtype=torch.float32):
    verts, topology = probe_mesh(*mesh_subdivisions)
    center, scale = normalization(verts)
    cameras = orbit_cameras([azimuth], 5.0, 30.0, 2.0)
    clip = project_to_clip(normalize_vertices(verts, center, scale).to(dtype), cameras.world_to_clip)
    return verts, topology, clip


class RendererTests(PluginContractTests):
    """Subclass with ``plugin = YourRenderer`` (and ``config_overrides`` for its Config)."""

    @pytest.fixture(scope="class")
    @classmethod
    def renderer(cls, plugin_config):
        instance = cls.plugin(plugin_config)
        try:
            instance.rasterize(clip_from_ndc([[0, 0], [1, 0], [0, 1]], 2.0)[None], torch.tensor([[0, 1, 2]]), (4, 4))
        except RendererUnavailableError as error:
            pytest.skip(str(error))
        return instance

    # -- the plugin contract ------------------------------------------------------------------

    def test_outputs_have_documented_shapes_dtypes_and_background(self, renderer):
        clip = clip_from_ndc([[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5]], 3.0)
        raster = renderer.rasterize(torch.stack([clip, clip]), torch.tensor([[0, 1, 2]]), (24, 32))
        assert isinstance(raster, RasterOutput)
        assert raster.triangle_id.shape == (2, 24, 32) and raster.triangle_id.dtype == torch.int64
        assert raster.depth.shape == (2, 24, 32) and raster.depth.dtype == torch.float32
        background = raster.triangle_id < 0
        assert background.any() and (~background).any()
        assert (raster.triangle_id[background] == -1).all()
        assert torch.isinf(raster.depth[background]).all() and (raster.depth[background] > 0).all()

    def test_covers_exactly_the_pixel_centres_inside_a_triangle_with_row_0_on_top(self, renderer):
        height, width = 40, 56
        corners = [[-0.9, 0.9], [-0.9, -0.3], [0.3, 0.9]]  # right angle at the top left
        raster = renderer.rasterize(clip_from_ndc(corners, 2.0)[None], torch.tensor([[0, 1, 2]]), (height, width))
        x, y = _pixel_centres(height, width)
        expected = (x >= -0.9) & (y <= 0.9) & (y >= x + 0.6)
        margin = torch.minimum(torch.minimum((x + 0.9).abs(), (y - 0.9).abs()), (y - x - 0.6).abs() / 2 ** 0.5)
        clear = margin > 1e-4
        assert torch.equal(raster.mask[0][clear], expected[clear])
        mask = raster.mask[0]
        assert mask[: height // 2].sum() > 4 * mask[height // 2:].sum()  # row 0 is the top
        assert mask[:, : width // 2].sum() > 4 * mask[:, width // 2:].sum()  # column 0 is the left

    def test_depth_is_the_view_depth_w_of_the_visible_surface(self, renderer):
        flat = clip_from_ndc([[-1, -1], [1, -1], [0, 1]], 2.5)
        raster = renderer.rasterize(flat[None], torch.tensor([[0, 1, 2]]), (16, 16))
        assert torch.allclose(raster.depth[raster.mask], torch.tensor(2.5), rtol=1e-5)
        slanted = torch.cat([clip_from_ndc([[-1, -1]], 1.5), clip_from_ndc([[1, -1]], 3.0),
                             clip_from_ndc([[0, 1]], 6.0)])
        raster = renderer.rasterize(slanted[None], torch.tensor([[0, 1, 2]]), (16, 16))
        fragments = barycentrics(slanted[None].double(), torch.tensor([[0, 1, 2]]), raster)
        exact = fragments.bary @ slanted[:, 3].double()  # w is affine along the 3D triangle
        assert torch.allclose(raster.depth.reshape(-1)[fragments.pixel].double(), exact, rtol=1e-4)

    def test_the_nearer_triangle_wins_whatever_the_order(self, renderer):
        near = clip_from_ndc([[-0.8, -0.8], [0.6, -0.8], [-0.8, 0.6]], 2.0)
        far = clip_from_ndc([[-0.6, -0.6], [0.8, -0.6], [-0.6, 0.8]], 3.0)
        clip = torch.cat([far, near])[None]
        orders = ((torch.tensor([[0, 1, 2], [3, 4, 5]]), 1), (torch.tensor([[3, 4, 5], [0, 1, 2]]), 0))
        for triangles, near_id in orders:
            raster = renderer.rasterize(clip, triangles, (32, 32))
            x, y = _pixel_centres(32, 32)
            both = (x > -0.55) & (y > -0.55) & (x + y < -0.25)  # well inside both triangles
            assert (raster.triangle_id[0][both] == near_id).all()

    def test_cull_backfaces_skips_clockwise_triangles_only(self, renderer):
        clip = clip_from_ndc([[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5]], 2.0)[None]
        ccw, cw = torch.tensor([[0, 1, 2]]), torch.tensor([[0, 2, 1]])
        assert renderer.rasterize(clip, ccw, (16, 16), cull_backfaces=True).mask.any()
        assert not renderer.rasterize(clip, cw, (16, 16), cull_backfaces=True).mask.any()
        assert renderer.rasterize(clip, cw, (16, 16), cull_backfaces=False).mask.any()

    def test_triangles_with_a_corner_behind_the_camera_are_dropped(self, renderer):
        clip = clip_from_ndc([[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5], [0.2, 0.2]], 2.0)
        clip[3] = torch.tensor([0.1, 0.1, -1.0, -0.5])
        raster = renderer.rasterize(clip[None], torch.tensor([[0, 1, 3], [0, 1, 2]]), (16, 16))
        assert raster.mask.any() and set(raster.triangle_id[raster.mask].tolist()) == {1}

    def test_views_are_independent(self, renderer):
        left = clip_from_ndc([[-0.9, -0.5], [-0.1, -0.5], [-0.5, 0.5]], 2.0)
        right = clip_from_ndc([[0.1, -0.5], [0.9, -0.5], [0.5, 0.5]], 2.0)
        raster = renderer.rasterize(torch.stack([left, right, left]), torch.tensor([[0, 1, 2]]), (16, 16))
        assert raster.mask[0, :, :8].any() and not raster.mask[0, :, 8:].any()
        assert raster.mask[1, :, 8:].any() and not raster.mask[1, :, :8].any()
        assert torch.equal(raster.triangle_id[0], raster.triangle_id[2])

    def test_is_deterministic_and_leaves_inputs_untouched(self, renderer):
        _, topology, clip = _front_view((3, 2))
        before = clip.clone()
        first = renderer.rasterize(clip, topology.triangles, (48, 48))
        second = renderer.rasterize(clip, topology.triangles, (48, 48))
        assert torch.equal(first.triangle_id, second.triangle_id) and torch.equal(first.depth, second.depth)
        assert torch.equal(clip, before)
        as_double = renderer.rasterize(clip.double(), topology.triangles, (48, 48))
        assert (as_double.triangle_id == first.triangle_id).float().mean() > 0.99

    def test_sphere_covers_its_analytic_silhouette_area(self, renderer):
        verts, faces = icosphere(4)
        radius, distance, fov = 0.5, 2.0, 40.0
        cameras = orbit_cameras([30.0], 20.0, fov, distance)
        clip = project_to_clip(verts * radius, cameras.world_to_clip)
        raster = renderer.rasterize(clip, faces, (128, 128), cull_backfaces=True)
        focal = 1 / torch.tan(torch.deg2rad(torch.tensor(fov / 2)))
        silhouette_radius = focal * radius / (distance ** 2 - radius ** 2) ** 0.5  # NDC, cone tangent
        expected = torch.pi * silhouette_radius ** 2 / 4 * 128 * 128  # pixels (NDC spans 2 per side)
        assert abs(raster.mask.sum() / expected - 1) < 0.02  # polygonal sphere: slightly smaller

    # -- the core's differentiable path on this renderer's rasters -----------------------------

    def test_front_camera_sees_the_nose_tip_and_back_camera_does_not(self, renderer):
        for azimuth, visible in ((0.0, True), (180.0, False)):
            _, topology, clip = _front_view((4, 4), azimuth)
            raster = renderer.rasterize(clip, topology.triangles, (256, 256), cull_backfaces=False)
            tip = clip[0, topology.vertex_groups["nose_tip"][0]]
            column = int(((tip[0] / tip[3] + 1) * 128).floor().clamp(0, 255))
            row = int(((1 - tip[1] / tip[3]) * 128).floor().clamp(0, 255))
            seen = raster.depth[0, row - 1:row + 2, column - 1:column + 2]
            assert bool(((seen - tip[3]).abs() < 0.01 * tip[3]).any()) is visible

    @pytest.mark.parametrize("size", [64, 256])
    def test_whole_mesh_shift_and_zoom_get_the_exact_area_derivative(self, renderer, size):
        _, topology, clip = _front_view((5, 4))
        raster = renderer.rasterize(clip, topology.triangles, (size, size), cull_backfaces=True)
        edges = half_edges(topology.triangles, topology.num_vertices)
        coverage = raster.mask[..., None].float()
        area = raster.mask.sum().item()  # in pixels
        rows, columns = torch.meshgrid(torch.arange(size), torch.arange(size), indexing="ij")
        one_pixel = 2.0 / size
        # d/dt ∫ x over the silhouette shifted t pixels is its area A; zooming by 1 + t gives 2A.
        cases = {"right": (torch.tensor([one_pixel, 0, 0, 0]), columns, area),
                 "down": (torch.tensor([0, -one_pixel, 0, 0]), rows, area),
                 "zoom": (None, torch.ones(size, size), 2 * area)}
        for name, (direction, weight, exact) in cases.items():
            amount = torch.zeros((), requires_grad=True)
            offset = clip * torch.tensor([1.0, 1.0, 0, 0]) if direction is None else direction * clip[..., 3:4]
            alpha = silhouette_antialias(coverage, clip + amount * offset, topology.triangles, edges, raster,
                                         cull_backfaces=True)
            (alpha[0, ..., 0] * weight).sum().backward()
            ratio = amount.grad.item() / exact
            assert 0.8 <= ratio <= 1.25, f"{name}: coverage gradient is {ratio:.3f}× the exact area derivative"

    def test_barycentric_gradients_match_finite_differences(self, renderer):
        _, topology, clip = _front_view((1, 1), azimuth=30.0, dtype=torch.float64)
        raster = renderer.rasterize(clip, topology.triangles, (24, 24))
        clip = clip.detach().requires_grad_(True)
        assert torch.autograd.gradcheck(lambda c: barycentrics(c, topology.triangles, raster).bary, (clip,),
                                        eps=1e-6, atol=1e-5, fast_mode=True)

    def test_silhouette_gradients_match_finite_differences(self, renderer):
        _, topology, clip = _front_view((1, 1), azimuth=30.0, dtype=torch.float64)
        raster = renderer.rasterize(clip, topology.triangles, (24, 24), cull_backfaces=True)
        edges = half_edges(topology.triangles, topology.num_vertices)
        colors = torch.rand(1, 24, 24, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
        image = torch.cat([colors * raster.mask[..., None], raster.mask[..., None].double()], dim=-1)
        clip = clip.detach().requires_grad_(True)

        def function(c):
            return silhouette_antialias(image, c, topology.triangles, edges, raster, cull_backfaces=True)

        assert (function(clip) != image).any(), "no silhouette pixel was antialiased"
        assert torch.autograd.gradcheck(function, (clip,), eps=1e-6, atol=1e-5, fast_mode=True)

    def test_render_views_gives_images_and_vertex_gradients(self, renderer):
        verts, topology = probe_mesh(3, 2)
        verts = verts.clone().requires_grad_(True)
        cameras = orbit_cameras([0.0, 90.0, 180.0, 270.0], 10.0, 35.0, 1.8)
        views = render_views(verts, topology, cameras, renderer, (32, 32), albedo=lambda p: p + 0.5)
        assert views.rgb.shape == (4, 3, 32, 32) and views.alpha.shape == (4, 1, 32, 32)
        assert 0 <= views.rgb.min() and views.rgb.max() <= 1
        (views.rgb.mean() + views.alpha.mean()).backward()
        assert torch.isfinite(verts.grad).all() and verts.grad.abs().sum() > 0

    def test_baking_in_uv_space_reproduces_a_known_field(self, renderer):
        verts, topology = probe_mesh(2, 2)
        field = lambda points: (points + 0.5).clamp(0, 1)  # noqa: E731 - a known function of position
        textures = bake_textures(topology, verts, field, 256, renderer)
        assert sorted(textures) == topology.udim_tiles
        center, scale = normalization(verts)
        corners = normalize_vertices(verts, center, scale)[topology.triangles]  # [F, 3, 3]
        uvs = topology.uvs[topology.triangle_uvs]  # [F, 3, 2]
        weights = torch.tensor([[0.6, 0.2, 0.2], [0.2, 0.6, 0.2], [0.2, 0.2, 0.6], [1 / 3, 1 / 3, 1 / 3]])
        points = torch.einsum("sk,fkc->fsc", weights, corners).reshape(-1, 3)
        uv = torch.einsum("sk,fkc->fsc", weights, uvs).reshape(-1, 2)
        tile = 1001 + uv[:, 0].floor().long() + 10 * uv[:, 1].floor().long()
        column = ((uv[:, 0] % 1) * 256).long()
        row = ((1 - uv[:, 1] % 1) * 256).long()
        baked = torch.stack([torch.from_numpy(textures[int(t)][r, c]) for t, r, c in zip(tile, row, column)])
        error = (baked.float() / 255 - field(points)).abs()
        assert error.max() < 0.03
