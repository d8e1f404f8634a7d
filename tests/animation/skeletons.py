"""Small hand-made humanoid skeletons in known namings, for retargeting tests (no prior needed).

One layout, z-up metres front −y, standing on z = 0: hips at 1.0 m, legs straight down, arms
out sideways at ``arm_angle_deg`` below the horizontal (0: a T pose, 45: an A pose). A naming
maps the layout's humanoid bones to joint names; ``extra`` inserts a joint between the hips
and each upper leg (CMU's LHipJoint), so two skeletons differ in bone count.
"""

from __future__ import annotations

import numpy as np

from morph.animation import AnimationTarget
from morph.rigs.humanoid import RIG_HUMANOID

#: humanoid bone -> (humanoid parent, rest head before the arm rotation)
_LAYOUT = {
    "hips": ("", (0.0, 0.0, 1.0)), "spine": ("hips", (0.0, 0.0, 1.1)), "chest": ("spine", (0.0, 0.0, 1.25)),
    "neck": ("chest", (0.0, 0.0, 1.5)), "head": ("neck", (0.0, 0.0, 1.6)),
    "leftUpperLeg": ("hips", (0.1, 0.0, 0.95)), "leftLowerLeg": ("leftUpperLeg", (0.1, 0.0, 0.5)),
    "leftFoot": ("leftLowerLeg", (0.1, 0.0, 0.08)), "leftToes": ("leftFoot", (0.1, -0.12, 0.02)),
    "rightUpperLeg": ("hips", (-0.1, 0.0, 0.95)), "rightLowerLeg": ("rightUpperLeg", (-0.1, 0.0, 0.5)),
    "rightFoot": ("rightLowerLeg", (-0.1, 0.0, 0.08)), "rightToes": ("rightFoot", (-0.1, -0.12, 0.02)),
    "leftShoulder": ("chest", (0.05, 0.0, 1.45)), "leftUpperArm": ("leftShoulder", (0.18, 0.0, 1.45)),
    "leftLowerArm": ("leftUpperArm", (0.46, 0.0, 1.45)), "leftHand": ("leftLowerArm", (0.72, 0.0, 1.45)),
    "rightShoulder": ("chest", (-0.05, 0.0, 1.45)), "rightUpperArm": ("rightShoulder", (-0.18, 0.0, 1.45)),
    "rightLowerArm": ("rightUpperArm", (-0.46, 0.0, 1.45)), "rightHand": ("rightLowerArm", (-0.72, 0.0, 1.45)),
}


def _arm_head(bone: str, head: np.ndarray, angle: float) -> np.ndarray:
    """Rotate an arm joint about the upper arm's head (y axis) by ``angle`` downwards."""
    if "Arm" not in bone and "Hand" not in bone:
        return head
    side = "left" if bone.startswith("left") else "right"
    pivot = np.array(_LAYOUT[f"{side}UpperArm"][1])
    sign = 1.0 if side == "left" else -1.0
    c, s = np.cos(np.radians(angle)), np.sin(np.radians(angle))
    d = head - pivot
    return pivot + np.array([d[0] * c, d[1], -sign * d[0] * s])


def skeleton(naming: str, arm_angle_deg: float = 0.0, extra: bool = False, scale: float = 1.0,
             rig: str = "") -> AnimationTarget:
    names = RIG_HUMANOID[naming]
    joints, parents, heads = [], [], []
    for bone, (parent, head) in _LAYOUT.items():
        if extra and bone.endswith("UpperLeg"):
            joints.append(f"{bone}_hipjoint")
            parents.append(joints.index(names["hips"]))
            heads.append(np.array([0.5 * head[0], 0.0, 0.97]))
        parent_joint = joints[-1] if extra and bone.endswith("UpperLeg") else (names[parent] if parent else None)
        joints.append(names[bone])
        parents.append(joints.index(parent_joint) if parent_joint else -1)
        heads.append(_arm_head(bone, np.array(head, dtype=np.float64), arm_angle_deg))
    heads = np.array(heads) * scale
    humanoid = {bone: names[bone] for bone in _LAYOUT}
    return AnimationTarget(joint_names=tuple(joints), joint_parents=tuple(parents), rest_heads=heads, rig=rig or naming,
                           rest_pose="T" if arm_angle_deg < 25 else "A", humanoid=humanoid,
                           leg_length=float(heads[0, 2]))
