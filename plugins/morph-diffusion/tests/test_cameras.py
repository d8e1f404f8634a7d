"""MVDream's camera input, pinned with a concrete matrix and against MVDream's own camera code."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from morph.render.cameras import orbit_cameras
from morph_diffusion.cameras import mvdream_camera_input


def _mvdream_reference(elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    """bytedance/MVDream ``camera_utils``: y-up look-at, then ``convert_opengl_to_blender``."""
    elevation, azimuth = np.radians(elevation_deg), np.radians(azimuth_deg)
    eye = np.array([np.cos(elevation) * np.sin(azimuth), np.sin(elevation), np.cos(elevation) * np.cos(azimuth)])
    forward = -eye / np.linalg.norm(eye)
    right = np.cross(forward, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([right, up, -forward], axis=1)
    pose[:3, 3] = eye
    flip_yz = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], dtype=float)
    return flip_yz @ pose


def test_mvdream_input_of_the_front_view_is_mvdream_azimuth_90():
    cameras = orbit_cameras([0.0], 0.0, 40.0, 3.7)
    expected = torch.tensor([0.0, 0.0, 1.0, 1.0,
                             1.0, 0.0, 0.0, 0.0,
                             0.0, 1.0, 0.0, 0.0,
                             0.0, 0.0, 0.0, 1.0])
    assert torch.allclose(mvdream_camera_input(cameras)[0], expected, atol=1e-6)


@pytest.mark.parametrize("azimuth, elevation", [(0.0, 0.0), (37.0, 12.0), (-140.0, 28.0), (90.0, 5.0)])
def test_mvdream_input_matches_mvdreams_own_camera_at_azimuth_plus_90(azimuth, elevation):
    ours = mvdream_camera_input(orbit_cameras([azimuth], elevation, 30.0, 2.4))[0]
    reference = _mvdream_reference(elevation, azimuth + 90.0).reshape(16)  # row-major
    assert np.allclose(ours.numpy(), reference, atol=1e-5)
