"""Resampling a clip and picking its frames: what --fps and --frames do."""

from __future__ import annotations

import numpy as np
import pytest

from morph.animation import Clip
from morph.animation.rotations import slerp
from morph.animation.timing import parse_frame_range, resample, select_frames
from morph.errors import ConfigError

from .clips import axis_angle_quaternions


def _turning_clip(frames=5, fps=24.0):
    """One joint turning at a constant 10° per frame about z, the root moving 1 cm per frame, one weight ramping."""
    angles = np.radians(10.0 * np.arange(frames))
    rotations = axis_angle_quaternions([0, 0, 1], angles)[:, None]
    return Clip(fps=fps, joint_names=("root",), rotations=rotations,
                root_translation=np.stack([0.01 * np.arange(frames), np.zeros(frames), np.zeros(frames)], 1),
                expression_names=("jawOpen",), expression_weights=np.linspace(0, 1, frames)[:, None])


def test_slerp_takes_the_short_arc_at_constant_speed():
    a, b = axis_angle_quaternions([1, 0, 0], np.radians([0.0, 90.0]))
    middle = slerp(a, -b, np.array(0.5))  # −b is the same rotation as b: still the 45° between them
    np.testing.assert_allclose(np.abs(middle), axis_angle_quaternions([1, 0, 0], np.radians([45.0]))[0], atol=1e-12)


def test_resampling_to_twice_the_rate_interpolates_every_channel():
    clip = _turning_clip()
    doubled = resample(clip, 48.0)
    assert doubled.fps == 48.0 and doubled.num_frames == 9 and doubled.duration == pytest.approx(clip.duration)
    expected = axis_angle_quaternions([0, 0, 1], np.radians(5.0 * np.arange(9)))
    np.testing.assert_allclose(np.abs(np.sum(doubled.rotations[:, 0] * expected, axis=1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(doubled.root_translation[:, 0], 0.005 * np.arange(9), atol=1e-12)
    np.testing.assert_allclose(doubled.expression_weights[:, 0], np.linspace(0, 1, 9), atol=1e-12)
    halved = resample(clip, 12.0)
    assert halved.num_frames == 3
    np.testing.assert_allclose(halved.root_translation[:, 0], [0.0, 0.02, 0.04], atol=1e-12)


def test_frame_ranges_are_python_slices_of_the_clip():
    assert parse_frame_range("2:4", 10) == (2, 4)
    assert parse_frame_range("7:", 10) == (7, 10)
    assert parse_frame_range(":3", 10) == (0, 3)
    assert parse_frame_range("-2:", 10) == (8, 10)
    assert parse_frame_range("0:99", 10) == (0, 10)
    cut = select_frames(_turning_clip(), 1, 3)
    assert cut.num_frames == 2 and cut.root_translation[0, 0] == pytest.approx(0.01)
    for bad in ("3", "a:b", "4:2", ""):
        with pytest.raises(ConfigError, match="--frames"):
            parse_frame_range(bad, 10)
    with pytest.raises(ConfigError, match="--fps"):
        resample(_turning_clip(), 0.0)
