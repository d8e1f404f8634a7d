"""Orthographic cameras: parallel projection (image independent of distance), w = 1 clip
coordinates, exact affine barycentrics, nearest surface wins with every renderer."""

from __future__ import annotations

import pytest
import torch

from morph.errors import ConfigError
from morph.render import render_views
from morph.render.barycentrics import barycentrics, pixel_centers_ndc
from morph.render.cameras import (orbit_cameras, orthographic_cameras, project_to_clip, raster_clip,
                                  view_depth_from_raster)
from morph.render.turntable import ORTHO_MARGIN, turntable_cameras, turntable_views
from morph.types import MeshTopology


def _quads(depths: list[float], half_sizes: list[float]) -> tuple[torch.Tensor, MeshTopology]:
    """Axis-aligned squares facing −y (the front camera) at y = depth, two CCW triangles each."""
    verts, tris = [], []
    for index, (y, h) in enumerate(zip(depths, half_sizes)):
        base = 4 * index
        verts += [[-h, y, -h], [h, y, -h], [h, y, h], [-h, y, h]]
        tris += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    triangles = torch.tensor(tris)
    n = len(verts)
    topology = MeshTopology(triangles=triangles, polygon_sizes=torch.full((len(tris),), 3),
                            polygon_vertices=triangles.reshape(-1), uvs=torch.zeros(n, 2),
                            polygon_uvs=triangles.reshape(-1), triangle_uvs=triangles,
                            triangle_polygon=torch.arange(len(tris)), num_vertices=n)
    return torch.tensor(verts, dtype=torch.float32), topology


def test_clip_w_is_one_and_x_y_are_the_camera_plane_over_the_half_height():
    cameras = orthographic_cameras([0.0], 0.0, 0.55, distance=3.0)
    points = torch.tensor([[0.0, 0.0, 0.0], [0.275, 0.3, 0.0], [0.0, -0.4, 0.55]])
    clip = project_to_clip(points, cameras.world_to_clip)[0]
    assert torch.allclose(clip[:, 3], torch.ones(3))
    assert torch.allclose(clip[:, 0], torch.tensor([0.0, 0.5, 0.0]), atol=1e-6)  # +x is image right
    assert torch.allclose(clip[:, 1], torch.tensor([0.0, 0.0, 1.0]), atol=1e-6)  # +z is image up
    assert cameras.is_orthographic and float(cameras.fov_y_deg[0]) == 0.0
    assert not turntable_cameras("perspective").is_orthographic


def test_an_objects_image_does_not_change_with_camera_distance(renderer, small_mesh):
    """Parallel projection: the same mask from 1.5 and from 40 units; a pinhole's image shrinks."""
    verts, topology = small_mesh
    masks = []
    for distance in (1.5, 40.0):
        cameras = orthographic_cameras([0.0, 90.0], 0.0, 0.55, distance)
        masks.append(render_views(verts, topology, cameras, renderer, (64, 64), textureless=True).mask)
    assert masks[0].sum() > 400
    assert torch.equal(masks[0], masks[1])
    pinhole = [render_views(verts, topology, orbit_cameras([0.0, 90.0], 0.0, 30.0, distance), renderer, (64, 64),
                            textureless=True).mask.sum() for distance in (2.0, 4.0)]
    assert pinhole[1] < 0.4 * pinhole[0]  # a pinhole's image shrinks about with the square of the distance


def test_the_box_fills_the_stated_margin(renderer):
    """A unit square facing the camera spans 1 / ORTHO_MARGIN of the image side."""
    verts, topology = _quads([0.0], [0.5])
    size = 220
    _, shape = turntable_views(verts, topology, renderer, size=size, projection="orthographic")
    covered = (shape[0].mean(0) < 0.999).any(0)  # the front view's covered columns
    assert covered.sum().item() == pytest.approx(size / ORTHO_MARGIN, abs=1.0)


@pytest.mark.parametrize("renderer_name, settings", [("torch", {}), ("torch", {"kernel": "torch"}), ("moderngl", {})],
                         ids=["torch-numba", "torch-formulation", "moderngl"])
def test_the_nearest_surface_wins_and_depth_is_the_view_depth(renderer_name, settings):
    """Every rasterizer (the torch formulation is CUDA's path) orders by the w that raster_clip sets."""
    from morph.registry import get_plugin_class

    cls = get_plugin_class("renderer", renderer_name)
    try:
        renderer = cls(cls.Config(**settings))
        renderer.rasterize(torch.tensor([[[0.0, 0.0, 0.0, 1.0]] * 3]), torch.tensor([[0, 1, 2]]), (4, 4))
    except Exception as exc:  # noqa: BLE001 - no EGL on this machine
        pytest.skip(f"{renderer_name} unavailable: {exc}")
    # a big square far away, drawn first, and a small one nearer: the small one must cover it
    for order in ([0.2, -0.2], [-0.2, 0.2]):
        verts, topology = _quads(order, [0.4, 0.2] if order[0] > 0 else [0.2, 0.4])
        cameras = orthographic_cameras([0.0], 0.0, 0.5, 2.0)
        views = render_views(verts, topology, cameras, renderer, (32, 32), textureless=True, antialias=False)
        centre = views.raster.triangle_id[0, 16, 16].item()
        near_square = 0 if order[0] < 0 else 1
        assert centre // 2 == near_square
        # normalised (longest side 0.8 -> 1) the near square lies at y = −0.25, 1.75 from a camera
        # at distance 2 on −y; the far one at 2.25
        depth = views.depth[0, 0]
        assert depth[16, 16].item() == pytest.approx(1.75, abs=1e-4)
        assert depth[2, 2].item() == pytest.approx(2.25, abs=1e-4)


def test_barycentrics_are_affine_and_interpolate_the_pixel_centre(renderer, small_mesh):
    """With w = 1 the recomputed barycentrics put the interpolated point exactly under the pixel centre."""
    verts, topology = small_mesh
    cameras = orthographic_cameras([30.0], 20.0, 0.6, 2.0)
    from morph.render.cameras import normalization, normalize_vertices

    verts_norm = normalize_vertices(verts, *normalization(verts))
    clip = project_to_clip(verts_norm, cameras.world_to_clip)
    raster = renderer.rasterize(raster_clip(clip, cameras), topology.triangles, (48, 48))
    fragments = barycentrics(clip, topology.triangles, raster)
    assert fragments.pixel.numel() > 300
    assert (fragments.bary >= -1e-4).all()
    corners = clip[0].index_select(0, fragments.corners.reshape(-1)).reshape(-1, 3, 4)
    point = (fragments.bary[..., None] * corners).sum(1)
    x, y = pixel_centers_ndc(fragments.pixel, 48, 48)
    assert torch.allclose(point[:, 0], x, atol=1e-5) and torch.allclose(point[:, 1], y, atol=1e-5)
    depth = view_depth_from_raster(raster.depth, cameras).reshape(-1)[fragments.pixel]
    eye = cameras.eye_world[0]
    forward = -cameras.camera_to_world[0, :3, 2]
    world = (fragments.bary[..., None] * verts_norm.index_select(0, fragments.corners.reshape(-1)).reshape(-1, 3, 3)).sum(1)
    assert torch.allclose(depth, (world - eye) @ forward, atol=1e-4)


def test_orthographic_cameras_refuse_bad_values():
    with pytest.raises(ConfigError, match="half_height must be > 0"):
        orthographic_cameras([0.0], 0.0, 0.0)
    with pytest.raises(ConfigError, match="distance must be >= 1"):
        orthographic_cameras([0.0], 0.0, 0.5, 0.5)
    with pytest.raises(ConfigError, match="projection 'fisheye'"):
        turntable_cameras("fisheye")
