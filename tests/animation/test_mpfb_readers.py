"""Blender's F-curve Bézier evaluation (hand-computed values), bone frames, the MPFB2 walk cycle
and FK poses on a hand-made skeleton, and read_motion's format dispatch."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from morph.animation import read_motion
from morph.animation.blender import FCurve, bezier_segment_value, bone_matrix
from morph.animation.bvh import write_bvh
from morph.animation.mpfb import read_fk_pose, read_walk_cycle
from morph.io.motion import read_motion_file
from morph.animation.skinning import joint_world_transforms
from morph.errors import InputFileError

from .skeletons import skeleton

anny = pytest.importorskip("anny")
MPFB = Path(anny.__file__).parent / "data" / "mpfb2"
WALK = MPFB / "walkcycles" / "crappy_experimental_female.json"


def test_bezier_segment_against_hand_computed_values():
    # x(t) = 4.5 t (1 − t) + 3 t³, y(t) = 3 t (1 − t): at t = 1/4, x = 0.890625 and y = 0.5625
    assert bezier_segment_value((0, 0), (1.5, 1), (1.5, 1), (3, 0), np.array([0.890625]))[0] == pytest.approx(0.5625)
    # evenly spaced handles: x = 3t, so frame 1 is t = 1/3 and y = 2/3
    assert bezier_segment_value((0, 0), (1, 1), (2, 1), (3, 0), np.array([1.0]))[0] == pytest.approx(2 / 3)
    # overlong handles (2.5 + 2.5 > 3 frames) are scaled by 3/5 first, as Blender does: y = 1.8 t (1 − t)
    assert bezier_segment_value((0, 0), (2.5, 1), (0.5, 1), (3, 0), np.array([0.890625]))[0] == pytest.approx(0.3375)


def test_fcurve_holds_outside_its_keys_and_hits_them():
    curve = FCurve(frames=np.array([0.0, 10.0]), values=np.array([1.0, 3.0]),
                   handles_left=np.array([[-3.0, 1.0], [7.0, 3.0]]), handles_right=np.array([[3.0, 1.0], [13.0, 3.0]]),
                   interpolations=("BEZIER", "BEZIER"))
    np.testing.assert_allclose(curve(np.array([-5.0, 0.0, 5.0, 10.0, 15.0])), [1.0, 1.0, 2.0, 3.0, 3.0])
    linear = FCurve(frames=curve.frames, values=curve.values, handles_left=curve.handles_left,
                    handles_right=curve.handles_right, interpolations=("LINEAR", "LINEAR"))
    assert linear(np.array([2.5]))[0] == pytest.approx(1.5)


def test_bone_matrix_is_blenders():
    # a bone along +y with no roll is the identity; pointing down, its z axis is world +y (Blender's rule)
    np.testing.assert_allclose(bone_matrix([0, 0, 0], [0, 1, 0], 0.0), np.eye(3), atol=1e-12)
    down = bone_matrix([0, 0, 0], [0, 0, -1], 0.0)
    np.testing.assert_allclose(down[:, 1], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(down[:, 2], [0, 1, 0], atol=1e-12)
    rolled = bone_matrix([0, 0, 0], [0, 1, 0], np.pi / 2)
    np.testing.assert_allclose(rolled[:, 0], [0, 0, -1], atol=1e-12)  # roll turns x about the bone
    assert np.linalg.det(bone_matrix([0, 0, 0], [0.3, -0.2, 0.9], 0.4)) == pytest.approx(1.0)


@pytest.mark.parametrize("naming, arms", [("game_engine", 45.0), ("cmu_mb", 0.0)])
def test_walk_cycle_on_a_hand_made_skeleton(naming, arms):
    target = skeleton(naming, arm_angle_deg=arms)
    clip = read_walk_cycle(WALK, target, cycles=2)
    assert clip.fps == 24.0 and clip.num_frames == 81 and clip.joint_names == target.joint_names
    assert np.isfinite(clip.rotations).all() and np.allclose(np.linalg.norm(clip.rotations, axis=-1), 1.0)
    world = joint_world_transforms(clip, target)
    # a loop: frame 40 repeats frame 0's pose one stride ahead
    np.testing.assert_allclose(world[40, :, :3, :3], world[0, :, :3, :3], atol=1e-6)
    stride = world[40, 0, :3, 3] - world[0, 0, :3, 3]
    assert stride[1] < -0.5 and abs(stride[2]) < 1e-6  # forward (−y), level
    np.testing.assert_allclose(world[80, 0, :3, 3] - world[40, 0, :3, 3], stride, atol=1e-9)
    # the legs reach their IK goals: the ankles stay above the ground, the stance ankle still
    ankle = world[:, target.joint_names.index(target.humanoid["leftFoot"]), :3, 3]
    assert float(ankle[:, 2].min()) > 0.0
    assert float(np.linalg.norm(ankle[5, :2] - ankle[15, :2])) < 0.06 * target.leg_length


def test_fk_pose_on_a_hand_made_skeleton():
    target = skeleton("game_engine", arm_angle_deg=45.0)
    clip = read_fk_pose(MPFB / "poses" / "cmu_mb_fk" / "t-pose.json", target)  # another rig's naming
    assert clip.num_frames == 1
    posed = joint_world_transforms(clip, target)[0, :, :3, 3]
    shoulder, hand = (target.joint_names.index(target.humanoid[b]) for b in ("leftUpperArm", "leftHand"))
    arm = posed[hand] - posed[shoulder]
    assert abs(np.degrees(np.arcsin(arm[2] / np.linalg.norm(arm)))) < 12  # the T pose lifts A-pose arms


def test_read_motion_dispatches_by_format(tmp_path):
    target = skeleton("cmu_mb")
    walk = read_motion(WALK, target)
    assert read_motion_file(WALK).format == "mpfb_walk" and walk.num_frames == 41
    assert read_motion_file(MPFB / "poses" / "default_fk" / "t-pose.json").format == "mpfb_pose"
    bvh = write_bvh(tmp_path / "walk.bvh", walk, target)
    again = read_motion(bvh, target)
    np.testing.assert_allclose(joint_world_transforms(again, target)[..., :3, 3],
                               joint_world_transforms(walk, target)[..., :3, 3], atol=1e-5)


@pytest.mark.parametrize("content, message", [
    ("{not json", r"bad\.json: not a readable JSON motion file"),
    (json.dumps({"animation_data": {"root": {"0": {"location": {"values": [0, 0]}}}}, "metadata": {}}),
     r"bad\.json: animation_data\.root\.0\.location is malformed \(KeyError: 'metadata'\); each channel needs"),
    (json.dumps({"animation_data": {"tail": {"0": {"location": {"values": [0, 0, 0], "metadata": [
        {"handle_left": [0, 0], "handle_right": [0, 0]}] * 3}}}}, "metadata": {}}),
     r"bad\.json: the keyframes span one frame \(0\.0\); a cycle needs at least two"),
    (json.dumps({"skeleton_type": "game_engine", "bone_rotations": {"wing_l": [0, 0, 0]}}),
     r"bad\.json: bone_rotations\.wing_l is not a bone of rig 'game_engine'"),
])
def test_malformed_mpfb_files(tmp_path, content, message):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(InputFileError, match=message) as raised:
        read_motion(path, skeleton("game_engine"))
    assert "\n" not in str(raised.value)


def test_read_motion_passes_options_on():
    target = skeleton("game_engine")
    assert read_motion(WALK, target, cycles=2, fps=12.0).num_frames == 41  # 80 frames at 24 fps -> 12 fps
    assert read_motion(MPFB / "poses" / "game_engine_fk" / "t-pose.json", target, frames=3).num_frames == 3


def test_world_aligned_fk_equals_blenders_pose_matrices():
    """mpfb's FK (D_b = D_p · R_b B_b R_bᵀ) is Blender's P_b = P_p · R_p⁻¹ R_b · B_b, rewritten."""
    from morph.animation.blender import basis_matrices, load_mpfb_rig, mpfb_rig_path, pose_world
    from morph.animation.mpfb import _blender_deltas

    rig = load_mpfb_rig(mpfb_rig_path("game_engine"))
    rng = np.random.default_rng(2)
    euler = rng.uniform(-0.6, 0.6, size=(3, len(rig.names), 3))
    location = np.zeros((3, len(rig.names), 3))
    location[:, 0] = rng.normal(scale=0.1, size=(3, 3))
    basis = basis_matrices(3, len(rig.names), euler, location)
    blender = pose_world(rig, basis)
    delta, heads = _blender_deltas(rig, basis[..., :3, :3], location[:, 0], {})
    np.testing.assert_allclose(delta, blender[..., :3, :3] @ np.swapaxes(rig.rest[:, :3, :3], -1, -2), atol=1e-12)
    np.testing.assert_allclose(heads, blender[..., :3, 3], atol=1e-12)
