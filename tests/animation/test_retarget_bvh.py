"""Retargeting and BVH on hand-made skeletons: round trip, T vs A rest, leg-length scaling,
frame-rate resampling, fewer source bones, malformed files."""

from __future__ import annotations

import numpy as np
import pytest

from morph.animation import Clip
from morph.animation.bvh import read_bvh, read_bvh_source, write_bvh
from morph.animation.retarget import retarget, source_world
from morph.animation.rotations import matrix_quaternions, quaternion_matrices
from morph.animation.skinning import joint_world_transforms
from morph.errors import InputFileError

from .skeletons import skeleton


def _wave(target, frames: int = 12, fps: float = 30.0, seed: int = 0) -> Clip:
    """Smooth random rotations of every joint (up to ~40°) and a forward-moving root."""
    rng = np.random.default_rng(seed)
    count = len(target.joint_names)
    axes = rng.normal(size=(count, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    phase = rng.uniform(0, 2 * np.pi, size=count)
    t = np.arange(frames) / fps
    angles = 0.7 * np.sin(2 * np.pi * t[:, None] + phase)  # [T, J]
    quats = np.concatenate([np.sin(angles / 2)[..., None] * axes, np.cos(angles / 2)[..., None]], -1)
    quats[:, [i for i, name in enumerate(target.joint_names) if name.endswith("_hipjoint")]] = [0, 0, 0, 1.0]
    root = np.stack([0.02 * np.sin(t), -0.8 * t, 0.03 * np.cos(3 * t)], -1)
    return Clip(fps=fps, joint_names=target.joint_names, rotations=quats, root_translation=root, source="wave")


def _positions(clip, target):
    return joint_world_transforms(clip, target)[..., :3, 3]


def _mapped_positions(clip, target, bones):
    positions = _positions(clip, target)
    index = [target.joint_names.index(target.humanoid[bone]) for bone in bones]
    return positions[:, index]


def test_bvh_round_trip(tmp_path):
    target = skeleton("cmu_mb", extra=True)
    clip = _wave(target)
    path = write_bvh(tmp_path / "wave.bvh", clip, target)
    back = read_bvh(path, target)
    assert back.fps == pytest.approx(30.0) and back.num_frames == clip.num_frames
    np.testing.assert_allclose(quaternion_matrices(back.rotations), quaternion_matrices(clip.rotations), atol=1e-6)
    np.testing.assert_allclose(back.root_translation, clip.root_translation, atol=1e-6)
    source = read_bvh_source(path)  # written in centimetres: read back in metres
    order = [source.joint_names.index(name) for name in target.joint_names]
    np.testing.assert_allclose(source.rest_heads[order], target.rest_heads, atol=1e-7)


def test_any_channel_order_and_end_sites(tmp_path):
    text = """HIERARCHY
ROOT Hips
{
  OFFSET 0 100 0
  CHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Yrotation Xrotation Zrotation
    End Site
    {
      OFFSET 0 60 0
    }
  }
}
MOTION
Frames: 1
Frame Time: 0.04
0 100 10 90 0 0 0 90 0
"""
    path = tmp_path / "orders.bvh"
    path.write_text(text)
    source = read_bvh_source(path, scale=0.01)  # a 70-unit stub: auto scaling would take inches
    assert read_bvh_source(path).rest_heads[1, 2] == pytest.approx(110 * 0.0254)
    assert source.fps == pytest.approx(25.0)
    np.testing.assert_allclose(source.rest_heads, [[0, 0, 1.0], [0, 0, 1.1]], atol=1e-12)  # cm, y-up -> m, z-up
    np.testing.assert_allclose(source.root_translation[0], [0.0, -0.1, 0.0], atol=1e-12)  # +z (front) -> −y
    delta, heads = source_world(source)
    # Hips turned 90° about BVH x (= morph x): the spine, straight up at rest, points to morph −y
    np.testing.assert_allclose(heads[0, 1] - heads[0, 0], [0.0, -0.1, 0.0], atol=1e-9)


@pytest.mark.parametrize("text, message", [
    ("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0\n}\n", r"orders\.bvh:5: expected a number for Hips's OFFSET, found '\}'"),
    ("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xrotation Yrotation Wrotation\n}\n",
     r"orders\.bvh:5: joint 'Hips' has unknown channel 'Wrotation'"),
    ("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Xrotation Yrotation\n}\nMOTION\nFrames: 2\n"
     "Frame Time: 0.1\n0 0 0\n0 0\n", r"orders\.bvh:11: the MOTION block has 5 values, but 2 frames of 3 channels need 6"),
    ("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Xrotation Yrotation\n}\nMOTION\nFrames: 1\n"
     "Frame Time: 0.1\n0 x 0\n", r"orders\.bvh:10: 'x' in the MOTION block is not a number"),
])
def test_malformed_bvh_names_file_and_line(tmp_path, text, message):
    path = tmp_path / "orders.bvh"
    path.write_text(text)
    with pytest.raises(InputFileError, match=message) as raised:
        read_bvh_source(path)
    assert "\n" not in str(raised.value) and "fix" in str(raised.value)


BODY = ("hips", "spine", "chest", "neck", "head", "leftUpperLeg", "leftLowerLeg", "leftFoot", "leftToes",
        "rightUpperLeg", "rightLowerLeg", "rightFoot", "leftUpperArm", "leftLowerArm", "leftHand",
        "rightUpperArm", "rightLowerArm", "rightHand")


def test_t_pose_source_plays_on_an_a_pose_target_in_world_space():
    source = skeleton("cmu_mb", arm_angle_deg=0.0, extra=True)    # T pose, CMU names, LHipJoint
    target = skeleton("game_engine", arm_angle_deg=45.0)          # A pose, Unreal names
    clip = _wave(source)
    motion_path_free = retarget(_as_motion(clip, source), target)
    # every mapped joint where the source's is (equal bone lengths: no scaling effect)
    np.testing.assert_allclose(_mapped_positions(motion_path_free, target, BODY),
                               _mapped_positions(clip, source, BODY), atol=1e-9)
    # the source's rest frame (identity rotations) puts the A-pose target's arms horizontal
    rest = Clip(fps=30, joint_names=source.joint_names, rotations=np.tile([0.0, 0, 0, 1], (1, len(source.joint_names), 1)),
                root_translation=np.zeros((1, 3)))
    arms = _mapped_positions(retarget(_as_motion(rest, source), target), target, ("leftUpperArm", "leftHand"))
    assert abs(arms[0, 1, 2] - arms[0, 0, 2]) < 1e-9


def test_root_motion_scales_with_leg_length():
    source = skeleton("cmu_mb")
    short = skeleton("game_engine", scale=0.5)
    clip = _wave(source)
    on_short = retarget(_as_motion(clip, source), short)
    hips_source = _mapped_positions(clip, source, ("hips",))[:, 0]
    hips_short = _mapped_positions(on_short, short, ("hips",))[:, 0]
    np.testing.assert_allclose(hips_short - short.rest_heads[0], 0.5 * (hips_source - source.rest_heads[0]), atol=1e-9)
    # and the whole pose is the source's, halved about the hips
    np.testing.assert_allclose(_mapped_positions(on_short, short, BODY) - hips_short[:, None],
                               0.5 * (_mapped_positions(clip, source, BODY) - hips_source[:, None]), atol=1e-9)


def test_frame_rate_resampling():
    source = skeleton("cmu_mb")
    clip = _wave(source, frames=7, fps=30.0)
    doubled = retarget(_as_motion(clip, source), source, fps=60.0)
    assert doubled.fps == 60.0 and doubled.num_frames == 13 and doubled.duration == pytest.approx(clip.duration)
    np.testing.assert_allclose(quaternion_matrices(doubled.rotations[::2]), quaternion_matrices(clip.rotations),
                               atol=1e-9)
    # a midway frame is the half-way rotation of its neighbours (slerp), the root halfway between
    r0, r1, mid = (quaternion_matrices(q) for q in (clip.rotations[2], clip.rotations[3], doubled.rotations[5]))
    np.testing.assert_allclose(np.swapaxes(r0, -1, -2) @ mid, np.swapaxes(mid, -1, -2) @ r1, atol=1e-9)
    np.testing.assert_allclose(doubled.root_translation[5], clip.root_translation[2:4].mean(0), atol=1e-12)
    halved = retarget(_as_motion(clip, source), source, fps=15.0)
    assert halved.num_frames == 4


def test_fewer_source_bones_leave_the_rest_at_rest():
    full = skeleton("game_engine")
    legs_only = skeleton("cmu_mb")
    keep = [i for i, name in enumerate(legs_only.joint_names) if "Arm" not in name and "Hand" not in name
            and "Shoulder" not in name]
    clip = _wave(legs_only)
    motion = _as_motion(clip, legs_only, keep=keep)
    result = retarget(motion, full)
    for name in ("clavicle_l", "upperarm_l", "lowerarm_l", "hand_l", "upperarm_r"):
        np.testing.assert_allclose(np.abs(result.rotations[:, full.joint_names.index(name)]),
                                   np.tile([0, 0, 0, 1.0], (clip.num_frames, 1)), atol=1e-12)
    legs = ("leftUpperLeg", "leftLowerLeg", "leftFoot", "rightFoot")
    np.testing.assert_allclose(_mapped_positions(result, full, legs), _mapped_positions(clip, legs_only, legs), atol=1e-9)


def _as_motion(clip, target, keep=None):
    """A clip on a hand-made skeleton as a SourceMotion (identity rests: the clip's convention)."""
    from morph.animation.retarget import SourceMotion

    keep = list(range(len(target.joint_names))) if keep is None else keep
    remap = {old: new for new, old in enumerate(keep)}
    parents = []
    for old in keep:
        parent = target.joint_parents[old]
        while parent >= 0 and parent not in remap:
            parent = target.joint_parents[parent]
        parents.append(remap.get(parent, -1))
    # world rotations of the kept joints, re-expressed relative to their kept parents
    world = joint_world_transforms(clip, target)[:, keep, :3, :3]
    local = np.array(world)
    for new, parent in enumerate(parents):
        if parent >= 0:
            local[:, new] = np.swapaxes(world[:, parent], -1, -2) @ world[:, new]
    return SourceMotion(joint_names=tuple(target.joint_names[i] for i in keep), joint_parents=tuple(parents),
                        rest_heads=target.rest_heads[keep], rest_orientations=np.tile(np.eye(3), (len(keep), 1, 1)),
                        rotations=matrix_quaternions(local), root_translation=clip.root_translation, fps=clip.fps,
                        humanoid={b: j for b, j in target.humanoid.items() if j in {target.joint_names[i] for i in keep}},
                        source="test")


def test_a_bvh_with_no_joint_in_common_is_refused(tmp_path):
    alien = skeleton("cmu_mb")
    renamed = {name: f"bone{i}" for i, name in enumerate(alien.joint_names)}
    path = write_bvh(tmp_path / "alien.bvh", _wave(alien), alien, joint_names=renamed)
    with pytest.raises(InputFileError, match=r"alien\.bvh: no joint of alien\.bvh \(BVH\) matches the target rig "
                                             r"game_engine by name or humanoid bone; rename the BVH joints"):
        read_bvh(path, skeleton("game_engine"))
