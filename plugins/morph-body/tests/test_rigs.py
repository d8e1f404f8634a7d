"""The body prior on each of anny's rigs: named joints, weights, per-shape skeletons, the humanoid
map and rest pose; the walk cycle's foot skate on tall and short bodies; a CMU-named BVH
retargeted by name and through the humanoid map; anny's FK T-pose."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from morph.animation import animation_target
from morph.animation.bvh import read_bvh, write_bvh
from morph.rigs.humanoid import REQUIRED_HUMANOID_BONES, arm_angle_deg, humanoid_map_problems
from morph.animation.mpfb import read_fk_pose, read_walk_cycle, walk_cycle_source
from morph.animation.skinning import joint_world_transforms, skin_vertices
from morph.protocols import is_humanoid

pytestmark = pytest.mark.slow  # a rig's first build fills anny's cache for it (about a minute each)

RIG_JOINTS = {"anny": (104, ["root", "upperleg01.L", "wrist.R"]),
              "default": (163, ["root", "jaw", "tongue00", "toe5-3.L"]),
              "game_engine": (53, ["Root", "pelvis", "thigh_l", "calf_l", "ball_l", "spine_03", "index_01_l"]),
              "mixamo": (52, ["mixamorig:Hips", "mixamorig:LeftUpLeg", "mixamorig:LeftHandIndex1"]),
              "cmu_mb": (31, ["Hips", "LHipJoint", "LeftUpLeg", "LeftArm", "Head", "LThumb"])}
FOOT_SKATE_M = 0.03
#: a foot is in stance while its walk-cycle IK target moves slower than this (m/s at the file's
#: scale; measured: 0.01-0.10 m/s in stance, up to 1.9 m/s in swing, the root at 0.5 m/s)
STANCE_SPEED = 0.15


def _walk_cycle() -> Path:
    import anny

    return Path(anny.__file__).parent / "data" / "mpfb2" / "walkcycles" / "crappy_experimental_female.json"


@pytest.mark.parametrize("rig", sorted(RIG_JOINTS))
def test_each_rig_builds_with_its_own_joints_and_weights(rig_prior, rig):
    prior = rig_prior(rig)
    topo = prior.topology
    count, names = RIG_JOINTS[rig]
    assert len(topo.joint_names) == count and set(names) <= set(topo.joint_names)
    assert prior.rig == rig and prior.rest_pose == "A"  # MakeHuman's base mesh: arms 47° down
    assert prior.model.metadata["rest_arm_angle_deg"] == pytest.approx(47.3, abs=1.0)
    torch.testing.assert_close(topo.skin_weights.double().sum(dim=1), torch.ones(topo.num_vertices, dtype=torch.float64),
                               atol=1e-5, rtol=0)
    assert int(topo.skin_joints.max()) < count
    lower, upper = prior.bounds
    joints = prior.joints(torch.stack([lower * (torch.arange(len(lower)) == 0), upper * (torch.arange(len(upper)) == 0)]))
    assert float((joints[1] - joints[0]).norm(dim=1).max()) > 0.05  # the skeleton follows the shape
    assert is_humanoid(prior) and humanoid_map_problems(prior.humanoid_bones, topo.joint_names, topo.joint_parents) == []
    assert set(REQUIRED_HUMANOID_BONES) <= set(prior.humanoid_bones)


def test_rig_is_part_of_the_cache_key(rig_prior):
    from morph_body.prior import BodyConfig, cached_prior_path

    paths = {cached_prior_path(BodyConfig(rig=rig, num_shapes=16, num_components=8)) for rig in RIG_JOINTS}
    assert len(paths) == len(RIG_JOINTS)
    assert cached_prior_path(BodyConfig(rig="game_engine")).name.startswith("body-game_engine-")


def test_unknown_rig_is_a_config_error():
    from morph.errors import ConfigError
    from morph_body.prior import BodyConfig, BodyPrior

    with pytest.raises(ConfigError, match=r"geometry.rig='unreal' is not a body rig; choose one of anny, default"):
        BodyPrior(BodyConfig(rig="unreal"))


def _tall_and_short(prior):
    lower, upper = prior.bounds
    count = len(lower)
    candidates = torch.zeros(2 * count, count)
    for k in range(count):
        candidates[2 * k, k], candidates[2 * k + 1, k] = lower[k], upper[k]
    heights = prior.vertices(candidates)[..., 2].max(dim=1).values
    k = int((heights[1::2] - heights[0::2]).abs().argmax())  # the component that changes height most
    pair = candidates[2 * k:2 * k + 2]
    order = heights[2 * k:2 * k + 2].argsort()
    return {"short": pair[order[0]], "tall": pair[order[1]]}


def _stance_frames(side: str) -> np.ndarray:
    """Frames of the walk cycle where ``side``'s foot IK target is still (module constants)."""
    _, goals = walk_cycle_source(_walk_cycle())
    ankle = goals[f"{side}_ankle"][:, :2]
    speed = np.linalg.norm(np.diff(ankle, axis=0), axis=1) * 24.0
    slow = speed < STANCE_SPEED
    return np.array([t for t in range(len(ankle)) if (t == 0 or slow[t - 1]) and (t == len(slow) or slow[t])])


@pytest.mark.parametrize("rig", ["game_engine", "cmu_mb"])
def test_walk_cycle_feet_stay_on_the_ground_in_stance(rig_prior, rig, record_property):
    prior = rig_prior(rig)
    topo = prior.topology
    report = {}
    for label, coeffs in _tall_and_short(prior).items():
        target = animation_target(prior, coeffs)
        clip = read_walk_cycle(_walk_cycle(), target)
        assert clip.num_frames == 41 and clip.fps == 24.0
        vertices = prior.vertices(coeffs[None])[0].double().numpy()
        world = joint_world_transforms(clip, target)
        height = float(vertices[:, 2].max())
        for side, group in (("left", "foot.L"), ("right", "foot.R")):
            # skinning is per vertex: the foot's own vertices, skinned alone, are where the whole body puts them
            foot = topo.vertex_groups[group].numpy()
            posed = skin_vertices(vertices[foot], topo.skin_joints.numpy()[foot], topo.skin_weights.numpy()[foot],
                                  world, target.rest_heads)
            lowest = posed[:, :, 2].min(axis=1)
            stance = _stance_frames(side)
            assert len(stance) >= 15
            worst = float(np.abs(lowest[stance]).max())
            report[f"{label} ({height:.2f} m) {group}"] = round(worst * 100, 2)
            assert worst < FOOT_SKATE_M, (label, group, lowest[stance])
            assert float(lowest.max()) > float(np.abs(lowest[stance]).max())  # the swing foot lifts
        hips = joint_world_transforms(clip, target)[:, target.joint_names.index(target.humanoid["hips"]), :3, 3]
        assert float(hips[0, 1] - hips[-1, 1]) > 0.4 * target.leg_length  # it walks forward (−y)
    record_property("foot_skate_cm", report)
    print(f"\nwalk cycle on {rig}: worst |lowest foot vertex| in stance, cm: {report}")


def test_cmu_bvh_retargets_by_name_and_through_the_humanoid_map(rig_prior, tmp_path, record_property):
    """No real CMU file is here: the BVH is written from the walk cycle evaluated on cmu_mb (CMU names)."""
    cmu, game = rig_prior("cmu_mb"), rig_prior("game_engine")
    coeffs = _tall_and_short(cmu)["tall"]
    cmu_target, game_target = animation_target(cmu, coeffs), animation_target(game, coeffs)
    walk = read_walk_cycle(_walk_cycle(), cmu_target)
    path = write_bvh(tmp_path / "walk_cmu.bvh", walk, cmu_target)
    assert "JOINT LeftUpLeg" in path.read_text() and "ROOT Hips" in path.read_text()
    truth = joint_world_transforms(walk, cmu_target)[..., :3, 3]

    by_name = read_bvh(path, cmu_target)
    by_name_error = np.abs(joint_world_transforms(by_name, cmu_target)[..., :3, 3] - truth).max()
    assert by_name_error < 1e-5

    mapped = read_bvh(path, game_target)
    posed = joint_world_transforms(mapped, game_target)[..., :3, 3]
    errors = {}
    for bone, cmu_joint in cmu_target.humanoid.items():
        game_joint = game_target.humanoid.get(bone)
        if game_joint is None:
            continue
        i, j = cmu_target.joint_names.index(cmu_joint), game_target.joint_names.index(game_joint)
        if np.linalg.norm(cmu_target.rest_heads[i] - game_target.rest_heads[j]) > 0.005:
            continue  # the rigs put this joint elsewhere (spine, toes): not the same point to compare
        errors[bone] = float(np.linalg.norm(posed[:, j] - truth[:, i], axis=1).max())
    assert {"hips", "leftUpperLeg", "leftFoot", "rightHand", "head"} <= set(errors)
    record_property("bvh_mapped_error_m", errors)
    print(f"\nCMU BVH -> cmu_mb by name: max error {by_name_error * 1000:.4f} mm; -> game_engine through the "
          f"humanoid map, max error per joint (mm): { {k: round(v * 1000, 2) for k, v in errors.items()} }")
    assert max(errors.values()) < 0.01


@pytest.mark.parametrize("rig", ["game_engine", "cmu_mb"])
def test_fk_t_pose_file_puts_the_arms_level(rig_prior, rig):
    import anny

    prior = rig_prior(rig)
    target = animation_target(prior, torch.zeros(prior.num_coefficients))
    pose = Path(anny.__file__).parent / "data" / "mpfb2" / "poses" / f"{rig}_fk" / "t-pose.json"
    clip = read_fk_pose(pose, target)
    posed = joint_world_transforms(clip, target)[0, :, :3, 3]
    assert arm_angle_deg(target.rest_heads, target.joint_names, target.humanoid) > 40  # A at rest
    assert abs(arm_angle_deg(posed, target.joint_names, target.humanoid)) < 5        # T after it (measured 1.3-2.3°)


def test_prior_info_shows_rig_rest_pose_and_joints(rig_prior, body_cache_dir):
    import json
    import os
    import subprocess
    import sys

    rig_prior("cmu_mb")
    env = {**os.environ, "MORPH_CACHE_DIR": str(body_cache_dir)}
    result = subprocess.run([sys.executable, "-m", "morph_cli", "prior", "info", "body", "geometry.rig=cmu_mb",
                             "geometry.num_shapes=16", "geometry.num_components=8", "--json"],
                            capture_output=True, text=True, env=env, timeout=300)
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    assert (info["rig"], info["rest_pose"], info["joints"]) == ("cmu_mb", "A", 31)
    assert info["joint_names"][0] == "Hips" and "LeftToeBase" in info["joint_names"]
    assert info["humanoid_bones"]["leftUpperLeg"] == "LeftUpLeg" and info["rest_arm_angle_deg"] > 40
    bad = subprocess.run([sys.executable, "-m", "morph_cli", "prior", "info", "body", "geometry.rigg=cmu_mb"],
                         capture_output=True, text=True, env=env, timeout=300)
    message = " ".join(bad.stderr.split())
    assert bad.returncode != 0 and "Traceback" not in bad.stderr
    assert "setting 'geometry.rigg=cmu_mb': geometry:body has no setting 'rigg'; did you mean geometry.rig?" in message
