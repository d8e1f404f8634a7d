"""A motion file is read once (morph.io.motion.read_motion_file: format, SHA-256, parsed content) and every
reader takes what that read returned: the clip comes out the same after the file itself is gone."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from morph.animation import animation_target, read_motion
from morph.animation.bvh import bvh_frames, write_bvh
from morph.animation.clip import AnimationTarget
from morph.animation.livelink import write_livelink_csv
from morph.animation.mpfb import read_fk_pose
from morph.errors import InputFileError
from morph.io.motion import SKELETAL_FORMATS, read_motion_file
from morph.testing.tiny_prior import TinyPrior

from .clips import expression_clip, swing_clip
from .test_gltf_motion import _animated_glb, _clip


def _tiny_target() -> tuple[TinyPrior, AnimationTarget]:
    prior = TinyPrior()
    return prior, animation_target(prior, torch.zeros(prior.num_coefficients))


def _bvh(folder: Path) -> tuple[Path, AnimationTarget]:
    _, target = _tiny_target()
    return write_bvh(folder / "swing.bvh", swing_clip(target, frames=7), target), target


def _glb(folder: Path) -> tuple[Path, AnimationTarget]:
    prior, target = _tiny_target()
    return _animated_glb(folder / "anim.glb", prior, target, _clip(target), "LINEAR"), target


def _csv(folder: Path) -> tuple[Path, AnimationTarget]:
    names = ("jawOpen", "eyeBlinkLeft")
    target = AnimationTarget((), (), np.zeros((0, 3)), expression_names=names)
    return write_livelink_csv(expression_clip(names, frames=12), folder / "face.csv"), target


@pytest.mark.parametrize("make, fmt", [(_bvh, "bvh"), (_glb, "gltf"), (_csv, "livelink")])
def test_the_reader_takes_what_the_one_read_returned(tmp_path, make, fmt):
    path, target = make(tmp_path)
    by_path = read_motion(path, target)
    data = path.read_bytes()
    motion = read_motion_file(path)
    assert motion.format == fmt and motion.sha256 == hashlib.sha256(data).hexdigest()
    assert motion.moves_skeleton == (fmt != "livelink")
    path.unlink()  # a reader that opened the file again would fail here
    again = read_motion(motion, target)
    assert again.joint_names == by_path.joint_names and again.num_frames == by_path.num_frames
    np.testing.assert_allclose(again.rotations, by_path.rotations)
    np.testing.assert_allclose(again.root_translation, by_path.root_translation)
    np.testing.assert_allclose(again.expression_weights, by_path.expression_weights)


def test_the_bvh_length_comes_from_the_same_read(tmp_path):
    path, _ = _bvh(tmp_path)
    motion = read_motion_file(path)
    path.unlink()
    frames, fps = bvh_frames(motion)
    assert frames == 7 and fps == pytest.approx(24.0)
    assert "bvh" in SKELETAL_FORMATS


def test_a_json_file_is_sniffed_from_its_content_and_a_reader_of_another_format_refuses_it(tmp_path):
    path = tmp_path / "pose.json"
    path.write_text(json.dumps({"skeleton_type": "default", "bone_rotations": {}}))
    motion = read_motion_file(path)
    assert motion.format == "mpfb_pose" and motion.content["skeleton_type"] == "default"
    walk = tmp_path / "walk.json"
    walk.write_text(json.dumps({"animation_data": {}}))
    walk_motion = read_motion_file(walk)
    assert walk_motion.format == "mpfb_walk"
    _, target = _tiny_target()
    with pytest.raises(InputFileError, match=r"walk\.json was read as MPFB2 walk cycle, not as MPFB2 FK pose"):
        read_fk_pose(walk_motion, target)
