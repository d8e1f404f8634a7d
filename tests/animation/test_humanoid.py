"""The humanoid bone tables and the map check (one line per problem, naming bone and joint)."""

from __future__ import annotations

import pytest

from morph.rigs.humanoid import (HUMANOID_BONES, REQUIRED_HUMANOID_BONES, RIG_HUMANOID, guess_humanoid,
                              humanoid_map_problems, rest_pose_of)

from .skeletons import skeleton


def test_vrm_names():
    assert len(HUMANOID_BONES) == 55 and HUMANOID_BONES[0] == "hips"
    assert {"upperChest", "leftThumbMetacarpal", "rightLittleDistal", "jaw", "leftEye"} <= set(HUMANOID_BONES)
    assert len(REQUIRED_HUMANOID_BONES) == 15


@pytest.mark.parametrize("naming", sorted(RIG_HUMANOID))
def test_every_table_names_known_bones_and_the_required_ones(naming):
    table = RIG_HUMANOID[naming]
    assert set(table) <= set(HUMANOID_BONES) and set(REQUIRED_HUMANOID_BONES) <= set(table)
    assert len(set(table.values())) == len(table)


@pytest.mark.parametrize("naming, rest", [("game_engine", 45.0), ("cmu_mb", 0.0), ("mixamo", 10.0)])
def test_a_good_map_has_no_problems_and_the_rest_pose_is_measured(naming, rest):
    target = skeleton(naming, arm_angle_deg=rest)
    assert humanoid_map_problems(target.humanoid, target.joint_names, target.joint_parents) == []
    assert rest_pose_of(target.rest_heads, target.joint_names, target.humanoid) == ("A" if rest > 25 else "T")
    assert guess_humanoid(target.joint_names)[0] == naming


def test_problems_are_named():
    target = skeleton("game_engine")
    broken = dict(target.humanoid, leftLowerLeg="calf_r", chest="no_such_joint", leftWing="clavicle_l",
                  rightHand="hand_l")
    del broken["hips"]
    problems = humanoid_map_problems(broken, target.joint_names, target.joint_parents)
    assert "unknown humanoid bone 'leftWing' (known: VRM 1.0 names such as 'hips', 'leftUpperLeg')" in problems
    assert "required humanoid bone 'hips' is not mapped" in problems
    assert "humanoid bone 'chest' maps to 'no_such_joint', which is not a joint of the rig" in problems
    assert "humanoid bones 'leftHand' and 'rightHand' both map to joint 'hand_l'" in problems
    assert "humanoid bone 'leftLowerLeg' -> 'calf_r' does not descend from 'leftUpperLeg' -> 'thigh_l' " \
           "in the rig's hierarchy" in problems


def test_namespaced_names_are_recognised():
    names = [f"mixamorig1:{joint.split(':')[1]}" for joint in skeleton("mixamo").joint_names]
    naming, mapping = guess_humanoid(names)
    assert naming in ("mixamo_plain", "mixamo") and mapping["leftUpperLeg"] == "mixamorig1:LeftUpLeg"
