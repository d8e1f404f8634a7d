"""The standard humanoid bones (VRM 1.0 / Unity) and the naming tables of known rigs.

A humanoid map names, for each standard bone a skeleton has, the joint that plays it:
``{"hips": "pelvis", "leftUpperLeg": "thigh_l", …}``. Retargeting between two skeletons with
different names goes through both maps (:mod:`morph.animation.retarget`); priors expose theirs
as ``humanoid_bones`` (:class:`morph.protocols.HumanoidPrior`) and the conformance suite checks
it with :func:`humanoid_map_problems`.

``RIG_HUMANOID`` holds the tables of the namings morph knows: the MPFB2 rigs anny ships
(``default``/``default_no_toes``/``anny``: MakeHuman's names; ``game_engine``: the Unreal
mannequin's; ``mixamo``: ``mixamorig:*``; ``cmu_mb``: the CMU motion-capture BVH names), which
also serve BVH and glTF files in those namings. :func:`humanoid_for` filters a table to the
joints a skeleton really has and :func:`guess_humanoid` picks the table whose names match.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

__all__ = ["HUMANOID_BONES", "REQUIRED_HUMANOID_BONES", "HUMANOID_PARENT", "RIG_HUMANOID",
           "humanoid_for", "guess_humanoid", "humanoid_map_problems", "unknown_bone_problem", "rest_pose_of",
           "arm_angle_deg"]

_SIDES = ("left", "right")
_FINGERS = {"Thumb": ("Metacarpal", "Proximal", "Distal"), "Index": ("Proximal", "Intermediate", "Distal"),
            "Middle": ("Proximal", "Intermediate", "Distal"), "Ring": ("Proximal", "Intermediate", "Distal"),
            "Little": ("Proximal", "Intermediate", "Distal")}


def _parents() -> dict[str, str]:
    """Each humanoid bone -> its humanoid parent (VRM 1.0's hierarchy; optional bones may be absent)."""
    parents = {"hips": "", "spine": "hips", "chest": "spine", "upperChest": "chest", "neck": "upperChest",
               "head": "neck", "jaw": "head"}
    for side in _SIDES:
        parents.update({f"{side}Eye": "head", f"{side}UpperLeg": "hips", f"{side}LowerLeg": f"{side}UpperLeg",
                        f"{side}Foot": f"{side}LowerLeg", f"{side}Toes": f"{side}Foot",
                        f"{side}Shoulder": "upperChest", f"{side}UpperArm": f"{side}Shoulder",
                        f"{side}LowerArm": f"{side}UpperArm", f"{side}Hand": f"{side}LowerArm"})
        for finger, segments in _FINGERS.items():
            previous = f"{side}Hand"
            for segment in segments:
                parents[f"{side}{finger}{segment}"] = previous
                previous = f"{side}{finger}{segment}"
    return parents


#: humanoid bone -> its parent in the humanoid hierarchy ("" for hips)
HUMANOID_PARENT: dict[str, str] = _parents()
#: the VRM 1.0 humanoid bone names, parents before children
HUMANOID_BONES: tuple[str, ...] = tuple(HUMANOID_PARENT)
#: the bones VRM 1.0 requires of every humanoid
REQUIRED_HUMANOID_BONES: tuple[str, ...] = ("hips", "spine", "head") + tuple(
    f"{side}{bone}" for side in _SIDES for bone in ("UpperArm", "LowerArm", "Hand", "UpperLeg", "LowerLeg", "Foot"))


def _sided(table: Mapping[str, str], left: str, right: str) -> dict[str, str]:
    """Expand ``{"UpperLeg": "thigh{s}"}`` to both sides (``{s}`` -> ``left``/``right`` suffix)."""
    out = {}
    for bone, pattern in table.items():
        out[f"left{bone}"] = pattern.format(s=left, S="Left")
        out[f"right{bone}"] = pattern.format(s=right, S="Right")
    return out


def _makehuman() -> dict[str, str]:
    # MakeHuman's default rig: spine05 (lowest) .. spine01 (upper chest), neck01..03, upperarm01/02
    # and lowerarm01/02 are twist pairs (the first of each is the humanoid bone), the thumb has
    # no metacarpal bone (finger1-1 is its metacarpal), metacarpal1..4 carry index..little.
    table = {"hips": "root", "spine": "spine04", "chest": "spine03", "upperChest": "spine01",
             "neck": "neck01", "head": "head", "jaw": "jaw"}
    sided = {"Eye": "eye{s}", "UpperLeg": "upperleg01{s}", "LowerLeg": "lowerleg01{s}", "Foot": "foot{s}",
             "Toes": "toe1-1{s}", "Shoulder": "clavicle{s}", "UpperArm": "upperarm01{s}",
             "LowerArm": "lowerarm01{s}", "Hand": "wrist{s}", "ThumbMetacarpal": "finger1-1{s}",
             "ThumbProximal": "finger1-2{s}", "ThumbDistal": "finger1-3{s}"}
    for number, finger in enumerate(("Index", "Middle", "Ring", "Little"), start=2):
        for segment, suffix in zip(_FINGERS[finger], ("1", "2", "3")):
            sided[f"{finger}{segment}"] = f"finger{number}-{suffix}{{s}}"
    table.update(_sided(sided, ".L", ".R"))
    return table


def _game_engine() -> dict[str, str]:
    table = {"hips": "pelvis", "spine": "spine_01", "chest": "spine_02", "upperChest": "spine_03",
             "neck": "neck_01", "head": "head"}
    sided = {"UpperLeg": "thigh{s}", "LowerLeg": "calf{s}", "Foot": "foot{s}", "Toes": "ball{s}",
             "Shoulder": "clavicle{s}", "UpperArm": "upperarm{s}", "LowerArm": "lowerarm{s}", "Hand": "hand{s}",
             "ThumbMetacarpal": "thumb_01{s}", "ThumbProximal": "thumb_02{s}", "ThumbDistal": "thumb_03{s}"}
    for finger, name in (("Index", "index"), ("Middle", "middle"), ("Ring", "ring"), ("Little", "pinky")):
        for segment, number in zip(_FINGERS[finger], ("01", "02", "03")):
            sided[f"{finger}{segment}"] = f"{name}_{number}{{s}}"
    table.update(_sided(sided, "_l", "_r"))
    return table


def _mixamo(prefix: str = "mixamorig:") -> dict[str, str]:
    table = {"hips": "Hips", "spine": "Spine", "chest": "Spine1", "upperChest": "Spine2", "neck": "Neck",
             "head": "Head"}
    sided = {"UpperLeg": "{S}UpLeg", "LowerLeg": "{S}Leg", "Foot": "{S}Foot", "Toes": "{S}ToeBase",
             "Shoulder": "{S}Shoulder", "UpperArm": "{S}Arm", "LowerArm": "{S}ForeArm", "Hand": "{S}Hand",
             "Eye": "{S}Eye"}
    for finger, name in (("Thumb", "Thumb"), ("Index", "Index"), ("Middle", "Middle"), ("Ring", "Ring"),
                         ("Little", "Pinky")):
        for segment, number in zip(_FINGERS[finger], ("1", "2", "3")):
            sided[f"{finger}{segment}"] = f"{{S}}Hand{name}{number}"
    table.update(_sided(sided, "", ""))
    return {bone: prefix + name for bone, name in table.items()}


def _cmu() -> dict[str, str]:
    # CMU mocap: Hips > LowerBack > Spine > Spine1 > Neck > Neck1 > Head; LHipJoint sits between
    # Hips and LeftUpLeg; one thumb bone (LThumb) and one finger bone (LeftHandIndex1 in the
    # original files, LeftHandFinger1 in MPFB2's cmu_mb rig).
    table = {"hips": "Hips", "spine": "LowerBack", "chest": "Spine", "upperChest": "Spine1", "neck": "Neck",
             "head": "Head", "leftThumbMetacarpal": "LThumb", "rightThumbMetacarpal": "RThumb"}
    sided = {"UpperLeg": "{S}UpLeg", "LowerLeg": "{S}Leg", "Foot": "{S}Foot", "Toes": "{S}ToeBase",
             "Shoulder": "{S}Shoulder", "UpperArm": "{S}Arm", "LowerArm": "{S}ForeArm", "Hand": "{S}Hand"}
    table.update(_sided(sided, "", ""))
    return table


#: naming -> humanoid bone -> joint name (a superset: filter with :func:`humanoid_for`)
RIG_HUMANOID: dict[str, dict[str, str]] = {
    "default": _makehuman(), "default_no_toes": _makehuman(), "anny": _makehuman(),
    "game_engine": _game_engine(), "mixamo": _mixamo(), "mixamo_plain": _mixamo(prefix=""), "cmu_mb": _cmu(),
}
# Real CMU BVH files name the hand's finger LeftHandIndex1; MPFB2's cmu_mb rig LeftHandFinger1.
RIG_HUMANOID["cmu_mb"].update(leftIndexProximal="LeftHandIndex1", rightIndexProximal="RightHandIndex1")


def humanoid_for(naming: str, joint_names: Sequence[str]) -> dict[str, str]:
    """``RIG_HUMANOID[naming]`` restricted to ``joint_names`` (bones whose joint is missing dropped)."""
    present = set(joint_names)
    return {bone: joint for bone, joint in RIG_HUMANOID[naming].items() if joint in present}


def guess_humanoid(joint_names: Sequence[str]) -> tuple[str, dict[str, str]]:
    """(naming, map) of the known naming covering most of the required bones of ``joint_names``;
    ("", {}) when none covers them all. Namespaces are ignored (``mixamorig1:Hips``,
    ``Armature|Hips``: what exporters prefix), the map keeps the full names."""
    plain = {name.replace("|", ":").rsplit(":", 1)[-1]: name for name in joint_names}
    best = ("", {})
    for naming in RIG_HUMANOID:
        for names, back in ((joint_names, None), (list(plain), plain)):
            mapping = humanoid_for(naming, names)
            if back is not None:
                mapping = {bone: back[joint] for bone, joint in mapping.items()}
            if all(bone in mapping for bone in REQUIRED_HUMANOID_BONES) and len(mapping) > len(best[1]):
                best = (naming, mapping)
    return best


def _ancestors(index: int, parents: Sequence[int]) -> set[int]:
    found = set()
    while parents[index] != -1 and parents[index] not in found:
        index = parents[index]
        found.add(index)
    return found


def unknown_bone_problem(bone: str, known) -> str:
    """What to say of a humanoid bone name that is not a VRM 1.0 one: Unity's capitalised ``Hips`` or
    ``LeftUpperLeg`` is named with its VRM spelling, anything else with examples."""
    spelled = {name.lower(): name for name in known}.get(str(bone).lower())
    if spelled:
        return (f"humanoid bone {bone!r} is spelled {spelled!r} in VRM 1.0 (bone names start with a small "
                f"letter: 'hips', 'leftUpperLeg'); rename it to {spelled!r}")
    return f"unknown humanoid bone {bone!r} (known: VRM 1.0 names such as 'hips', 'leftUpperLeg')"


def humanoid_map_problems(humanoid: Mapping[str, str], joint_names: Sequence[str],
                          joint_parents: Sequence[int]) -> list[str]:
    """What is wrong with a humanoid map for this skeleton (empty list: nothing).

    Checks: known bone names only; every required bone mapped; targets are joints of the
    skeleton, each used once; each bone's joint descends from the joint of its nearest mapped
    humanoid ancestor (``leftLowerLeg``'s from ``leftUpperLeg``'s).
    """
    problems = [unknown_bone_problem(bone, HUMANOID_PARENT) for bone in humanoid if bone not in HUMANOID_PARENT]
    problems += [f"required humanoid bone {bone!r} is not mapped" for bone in REQUIRED_HUMANOID_BONES
                 if bone not in humanoid]
    index = {name: i for i, name in enumerate(joint_names)}
    problems += [f"humanoid bone {bone!r} maps to {joint!r}, which is not a joint of the rig"
                 for bone, joint in humanoid.items() if joint not in index]
    seen: dict[str, str] = {}
    for bone, joint in humanoid.items():
        if joint in seen:
            problems.append(f"humanoid bones {seen[joint]!r} and {bone!r} both map to joint {joint!r}")
        seen.setdefault(joint, bone)
    for bone, joint in humanoid.items():
        if bone not in HUMANOID_PARENT or joint not in index:
            continue
        parent = HUMANOID_PARENT[bone]
        while parent and parent not in humanoid:
            parent = HUMANOID_PARENT[parent]
        if parent and humanoid[parent] in index and \
                index[humanoid[parent]] not in _ancestors(index[joint], joint_parents):
            problems.append(f"humanoid bone {bone!r} -> {joint!r} does not descend from {parent!r} -> "
                            f"{humanoid[parent]!r} in the rig's hierarchy")
    return problems


def arm_angle_deg(rest_heads: np.ndarray, joint_names: Sequence[str], humanoid: Mapping[str, str]) -> float:
    """Mean angle in degrees of the upper arms (upperArm -> lowerArm head) below the horizontal."""
    index = {name: i for i, name in enumerate(joint_names)}
    heads = np.asarray(rest_heads, dtype=np.float64)
    angles = []
    for side in _SIDES:
        arm = heads[index[humanoid[f"{side}LowerArm"]]] - heads[index[humanoid[f"{side}UpperArm"]]]
        angles.append(np.degrees(np.arcsin(-arm[2] / np.linalg.norm(arm))))
    return float(np.mean(angles))


def rest_pose_of(rest_heads: np.ndarray, joint_names: Sequence[str], humanoid: Mapping[str, str]) -> str:
    """``"T"`` when the upper arms are within 25° of the horizontal at rest, else ``"A"``."""
    return "T" if abs(arm_angle_deg(rest_heads, joint_names, humanoid)) < 25.0 else "A"
