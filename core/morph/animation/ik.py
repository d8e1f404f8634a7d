"""Two-bone inverse kinematics (hip-knee-ankle, shoulder-elbow-wrist) with a pole target.

Analytic: the middle joint lies in the plane of root, goal and pole, on the pole's side, at the
bone lengths from both ends (the law of cosines); a goal beyond reach straightens the limb
towards it. Each bone's world rotation relative to rest is the one taking its rest frame (bone
direction, and the rest bend direction perpendicular to it) onto the posed frame (bone
direction, and the direction towards the pole perpendicular to it), so the limb's twist
follows the pole as Blender's IK constraint's does.
"""

from __future__ import annotations

import numpy as np

__all__ = ["two_bone_ik", "frame_rotation"]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _perpendicular(v: np.ndarray, axis: np.ndarray) -> np.ndarray:
    return _unit(v - np.sum(v * axis, axis=-1, keepdims=True) * axis)


def frame_rotation(rest_along, rest_bend, along, bend) -> np.ndarray:
    """[..., 3, 3] rotation taking the frame (rest_along, rest_bend ⟂) onto (along, bend ⟂)."""
    def frame(a, b):
        a = _unit(np.asarray(a, dtype=np.float64))
        b = _perpendicular(np.asarray(b, dtype=np.float64), a)
        return np.stack([a, b, np.cross(a, b)], axis=-1)
    rest, posed = frame(rest_along, rest_bend), frame(along, bend)
    return posed @ np.swapaxes(rest, -1, -2)


def two_bone_ik(root: np.ndarray, rest_root: np.ndarray, rest_middle: np.ndarray, rest_end: np.ndarray,
                goal: np.ndarray, pole: np.ndarray, rest_bend: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Solve one limb for T frames.

    root [T, 3]: the limb root's posed position; rest_root/middle/end [3]: rest joint heads;
    goal [T, 3]: where the end joint should go; pole [T, 3]: a point on the bending side;
    rest_bend [3]: the direction the middle joint bends towards at rest (e.g. forward for a knee).
    Returns (upper [T, 3, 3], lower [T, 3, 3]) world rotations relative to rest, and the middle
    joint's posed position [T, 3].
    """
    upper_length = np.linalg.norm(rest_middle - rest_root)
    lower_length = np.linalg.norm(rest_end - rest_middle)
    to_goal = goal - root
    distance = np.clip(np.linalg.norm(to_goal, axis=-1), 1e-9, (upper_length + lower_length) * (1 - 1e-9))
    direction = _unit(to_goal)
    bend = _perpendicular(pole - root, direction)
    # law of cosines: the angle at the root between the goal direction and the upper bone
    cosine = (upper_length ** 2 + distance ** 2 - lower_length ** 2) / (2 * upper_length * distance)
    angle = np.arccos(np.clip(cosine, -1.0, 1.0))[:, None]
    middle = root + upper_length * (np.cos(angle) * direction + np.sin(angle) * bend)
    end = root + distance[:, None] * direction
    upper = frame_rotation(rest_middle - rest_root, rest_bend, middle - root, pole - root)
    lower = frame_rotation(rest_end - rest_middle, rest_bend, end - middle, pole - middle)
    return upper, lower, middle
