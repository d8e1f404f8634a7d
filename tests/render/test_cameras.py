"""Camera conventions, pinned with concrete matrices; the thesis' sampling; normalisation."""

from __future__ import annotations

import math

import pytest
import torch

from morph.errors import ConfigError, InvalidMeshError
from morph.render import CameraConfig
from morph.render.cameras import (ndc_focal, normalization, normalize_vertices,
                                  orbit_cameras, project_to_clip, sample_cameras)


def test_azimuth_0_is_on_minus_y_looking_at_the_front():
    cameras = orbit_cameras([0.0], 0.0, 90.0, 2.0)
    expected = torch.tensor([[1.0, 0.0, 0.0, 0.0],
                             [0.0, 0.0, -1.0, -2.0],
                             [0.0, 1.0, 0.0, 0.0],
                             [0.0, 0.0, 0.0, 1.0]])
    assert torch.allclose(cameras.camera_to_world[0], expected, atol=1e-6)
    assert torch.allclose(cameras.eye_world[0], torch.tensor([0.0, -2.0, 0.0]), atol=1e-6)


def test_azimuth_90_is_on_plus_x_and_elevation_lifts_the_eye():
    cameras = orbit_cameras([90.0, 0.0], [0.0, 30.0], 40.0, 2.0)
    expected = torch.tensor([[0.0, 0.0, 1.0, 2.0],
                             [1.0, 0.0, 0.0, 0.0],
                             [0.0, 1.0, 0.0, 0.0],
                             [0.0, 0.0, 0.0, 1.0]])
    assert torch.allclose(cameras.camera_to_world[0], expected, atol=1e-6)
    assert torch.allclose(cameras.eye_world[1], torch.tensor([0.0, -2 * math.cos(math.pi / 6), 1.0]), atol=1e-6)
    up = cameras.camera_to_world[1, :3, 1]
    assert up[2] > 0.8 and abs(float(up[0])) < 1e-6  # image up stays world up


def test_projection_puts_plus_x_right_plus_z_up_and_w_at_view_depth():
    cameras = orbit_cameras([0.0], 0.0, 90.0, 2.0)  # focal 1
    points = torch.tensor([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 0.5], [0.0, -1.0, 0.0]])
    clip = project_to_clip(points, cameras.world_to_clip)[0]
    ndc = clip[:, :2] / clip[:, 3:]
    assert torch.allclose(clip[:, 3], torch.tensor([2.0, 2.0, 2.0, 1.0]))
    assert torch.allclose(ndc, torch.tensor([[0.0, 0.0], [0.25, 0.0], [0.0, 0.25], [0.0, 0.0]]), atol=1e-6)
    assert float(ndc_focal(torch.tensor(90.0))) == pytest.approx(1.0)


def test_sampled_views_follow_the_thesis():
    generator = torch.Generator().manual_seed(3)
    config = CameraConfig()
    for _ in range(20):
        cameras = sample_cameras(config, generator)
        assert cameras.num_views == 4
        gaps = torch.remainder(cameras.azimuth_deg.diff(), 360.0)
        assert torch.allclose(gaps, torch.full((3,), 90.0), atol=1e-3)
        assert (cameras.azimuth_deg >= -180).all() and (cameras.azimuth_deg < 180).all()
        for name, (low, high) in (("fov_y_deg", config.fov_deg), ("elevation_deg", config.elevation_deg)):
            values = getattr(cameras, name)
            assert (values == values[0]).all() and low <= float(values[0]) <= high
        factor = cameras.distance / (config.object_radius * ndc_focal(cameras.fov_y_deg))
        assert (factor == factor[0]).all() and 1.0 - 1e-5 <= float(factor[0]) <= 1.2 + 1e-5


def test_sampling_is_reproducible_from_the_generator():
    first = sample_cameras(CameraConfig(), torch.Generator().manual_seed(7))
    again = sample_cameras(CameraConfig(), torch.Generator().manual_seed(7))
    other = sample_cameras(CameraConfig(), torch.Generator().manual_seed(8))
    assert torch.equal(first.world_to_clip, again.world_to_clip)
    assert not torch.equal(first.world_to_clip, other.world_to_clip)


def test_distance_frames_the_unit_cube_at_one_over_the_factor():
    """distance = object_radius · focal · factor: the cube's half-side 0.5 spans 1 / factor of NDC."""
    generator = torch.Generator().manual_seed(0)
    config = CameraConfig(elevation_deg=[0.0, 0.0])
    top = torch.tensor([[0.0, 0.0, 0.5]])
    for _ in range(20):
        cameras = sample_cameras(config, generator)
        clip = project_to_clip(top, cameras.world_to_clip)[:, 0]
        factor = cameras.distance / (0.5 * ndc_focal(cameras.fov_y_deg))
        assert torch.allclose(clip[:, 1] / clip[:, 3], 1 / factor, atol=1e-5)


def test_bad_camera_values_name_themselves():
    with pytest.raises(ConfigError, match="fov_deg"):
        orbit_cameras([0.0], 0.0, 190.0, 2.0)
    with pytest.raises(ConfigError, match="elevation_deg has 2 values for 3 views"):
        orbit_cameras([0.0, 1.0, 2.0], [0.0, 1.0], 40.0, 2.0)
    with pytest.raises(ConfigError, match="reversed"):
        sample_cameras(CameraConfig(fov_deg=[60.0, 15.0]), torch.Generator())


def test_normalization_maps_into_the_unit_cube_and_hides_scale_and_shift_from_the_gradient():
    verts = (torch.randn(100, 3) * torch.tensor([0.3, 0.1, 0.9]) + torch.tensor([1.0, 2.0, 3.0])).requires_grad_(True)
    center, scale = normalization(verts)
    assert center.requires_grad and scale.requires_grad
    assert not normalization(verts.detach())[1].requires_grad
    normalised = normalize_vertices(verts, center, scale).detach()
    size_and_shift = torch.tensor([1.0, 0.0], requires_grad=True)
    moved = verts.detach() * size_and_shift[0] + size_and_shift[1]
    (normalize_vertices(moved, *normalization(moved)) * torch.randn(100, 3)).sum().backward()
    assert size_and_shift.grad.abs().max() < 1e-5
    extent = normalised.amax(0) - normalised.amin(0)
    assert float(extent.max()) == pytest.approx(1.0)
    assert torch.allclose(normalised.amax(0) + normalised.amin(0), torch.zeros(3), atol=1e-6)
    batched_center, batched_scale = normalization(torch.stack([verts, 2 * verts]))
    assert batched_center.shape == (2, 3) and torch.allclose(batched_scale[1], 2 * scale)


@pytest.mark.parametrize("verts, message", [(torch.full((4, 3), float("nan")), "NaN"),
                                            (torch.ones(4, 3), "zero extent"),
                                            (torch.zeros(0, 3), "N > 0")])
def test_normalization_rejects_unusable_meshes(verts, message):
    with pytest.raises(InvalidMeshError, match=message):
        normalization(verts)


def _groups(cameras, size: int = 4):
    return cameras.azimuth_deg.reshape(-1, size), cameras.elevation_deg.reshape(-1, size), \
        cameras.fov_y_deg.reshape(-1, size), cameras.distance.reshape(-1, size)


def test_eight_views_are_two_groups_of_four_90_degrees_apart_with_independent_starts():
    """MVDream sees each 4-view group: it must span the circle (90° steps), not 135° (45° steps)."""
    config = CameraConfig(num_views=8)
    generator = torch.Generator().manual_seed(3)
    starts = []
    for _ in range(200):
        cameras = sample_cameras(config, generator)
        assert cameras.num_views == 8
        azimuth, elevation, fov, distance = _groups(cameras)
        steps = torch.remainder(azimuth[:, 1:] - azimuth[:, :-1], 360.0)
        assert torch.allclose(steps, torch.full_like(steps, 90.0), atol=1e-3)
        for values in (elevation, fov, distance):  # shared within a group
            assert torch.equal(values, values[:, :1].expand_as(values))
        starts.append(azimuth[:, 0])
    starts = torch.stack(starts)  # [200, 2]
    offset = torch.remainder(starts[:, 1] - starts[:, 0], 360.0)
    # independent uniform starts: the offset between the groups is itself uniform over the circle,
    # not a constant (45° would be the old evenly spaced 8 views)
    assert offset.std() > 60.0 and (offset < 180).float().mean().item() == pytest.approx(0.5, abs=0.2)
    assert abs(float(torch.corrcoef(starts.T)[0, 1])) < 0.3


def test_four_views_draw_exactly_as_one_group():
    """The 4-view recipe is unchanged: one group, the same draws as before groups existed."""
    generator = torch.Generator().manual_seed(11)
    cameras = sample_cameras(CameraConfig(), generator)
    reference = torch.Generator().manual_seed(11)
    fov, elevation, factor, first = (float(v) for v in torch.rand(4, generator=reference))
    fov, elevation, factor, first = 15 + 45 * fov, 30 * elevation, 1.0 + 0.2 * factor, -180 + 360 * first
    assert torch.allclose(cameras.fov_y_deg, torch.full((4,), fov))
    assert torch.allclose(cameras.elevation_deg, torch.full((4,), elevation))
    expected = torch.remainder(torch.tensor([first, first + 90, first + 180, first + 270]) + 180, 360) - 180
    assert torch.allclose(cameras.azimuth_deg, expected, atol=1e-4)
    assert torch.allclose(cameras.distance, torch.full((4,), 0.5 * float(ndc_focal(torch.tensor(fov))) * factor))


def test_views_that_are_not_whole_groups_are_refused():
    with pytest.raises(ConfigError, match=r"camera.num_views=6 is not a whole number of camera.views_per_group=4"):
        sample_cameras(CameraConfig(num_views=6), torch.Generator())
    from morph.run import resolve_config

    with pytest.raises(ConfigError, match=r"camera.num_views=6 is not a whole number"):
        resolve_config(None, ["camera.num_views=6"])
    assert sample_cameras(CameraConfig(num_views=2), torch.Generator()).num_views == 2  # one group of 2
