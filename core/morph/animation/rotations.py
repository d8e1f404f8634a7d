"""Quaternion and rotation-matrix helpers of the motion readers (numpy, float64, batched).

Quaternions are (x, y, z, w) as in glTF and :mod:`morph.animation.clip`. Written here rather
than taken from scipy because the core does not depend on scipy and the readers need only a
dozen lines of it: products, conversions, Euler angles in any axis order, slerp.
"""

from __future__ import annotations

import numpy as np

from .skinning import quaternion_matrices

__all__ = ["quaternion_matrices", "matrix_quaternions", "axis_angle_matrices", "euler_matrices",
           "matrix_euler", "rotation_between", "slerp", "positive_w"]

_AXES = {"X": 0, "Y": 1, "Z": 2}


def matrix_quaternions(matrices: np.ndarray) -> np.ndarray:
    """[..., 3, 3] rotation matrices -> [..., 4] unit quaternions (x, y, z, w), w >= 0."""
    m = np.asarray(matrices, dtype=np.float64)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    # Shepperd's method: pick the largest of 4w², 4x², 4y², 4z² for a well-conditioned square root
    trace = np.trace(m, axis1=1, axis2=2)
    candidates = np.stack([1 + 2 * m[:, 0, 0] - trace, 1 + 2 * m[:, 1, 1] - trace,
                           1 + 2 * m[:, 2, 2] - trace, 1 + trace], axis=1)
    best = candidates.argmax(axis=1)
    q = np.empty((len(m), 4))
    for case in range(4):
        rows = best == case
        if not rows.any():
            continue
        r = m[rows]
        s = np.sqrt(np.maximum(candidates[rows, case], 1e-300))  # = 2·|component|
        if case == 3:
            q[rows] = np.stack([(r[:, 2, 1] - r[:, 1, 2]) / (2 * s), (r[:, 0, 2] - r[:, 2, 0]) / (2 * s),
                                (r[:, 1, 0] - r[:, 0, 1]) / (2 * s), s / 2], axis=1)
        else:
            i, j, k = case, (case + 1) % 3, (case + 2) % 3
            out = np.empty((rows.sum(), 4))
            out[:, i] = s / 2
            out[:, j] = (r[:, j, i] + r[:, i, j]) / (2 * s)
            out[:, k] = (r[:, k, i] + r[:, i, k]) / (2 * s)
            out[:, 3] = (r[:, k, j] - r[:, j, k]) / (2 * s)
            q[rows] = out
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return positive_w(q).reshape(*shape, 4)


def positive_w(quaternions: np.ndarray) -> np.ndarray:
    """The same rotations with w >= 0 (q and −q are one rotation)."""
    q = np.array(quaternions, dtype=np.float64)
    return np.where(q[..., 3:4] < 0, -q, q)


def axis_angle_matrices(axis: int, angles: np.ndarray) -> np.ndarray:
    """[...] angles (radians) about the x (0), y (1) or z (2) axis -> [..., 3, 3]."""
    angles = np.asarray(angles, dtype=np.float64)
    c, s = np.cos(angles), np.sin(angles)
    out = np.zeros(angles.shape + (3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3
    out[..., axis, axis] = 1.0
    out[..., i, i], out[..., i, j], out[..., j, i], out[..., j, j] = c, -s, s, c
    return out


def euler_matrices(angles: np.ndarray, order: str) -> np.ndarray:
    """[..., 3] angles (radians) in ``order`` (e.g. "ZXY": angles[0] about z, …) -> the matrix
    ``R_order[0] · R_order[1] · R_order[2]`` (BVH's channel order; Blender's Euler "XYZ" is
    ``euler_matrices(angles[::-1], "ZYX")``)."""
    angles = np.asarray(angles, dtype=np.float64)
    result = axis_angle_matrices(_AXES[order[0]], angles[..., 0])
    for position in (1, 2):
        result = result @ axis_angle_matrices(_AXES[order[position]], angles[..., position])
    return result


def matrix_euler(matrices: np.ndarray, order: str) -> np.ndarray:
    """Inverse of :func:`euler_matrices` for a Tait–Bryan order (three distinct axes): [..., 3]."""
    m = np.asarray(matrices, dtype=np.float64)
    i, j, k = (_AXES[axis] for axis in order)
    sign = 1.0 if (j - i) % 3 == 1 else -1.0  # cyclic orders (XYZ, YZX, ZXY) vs the others
    middle = np.arcsin(np.clip(sign * m[..., i, k], -1.0, 1.0))
    first = np.arctan2(-sign * m[..., j, k], m[..., k, k])
    last = np.arctan2(-sign * m[..., i, j], m[..., i, i])
    return np.stack([first, middle, last], axis=-1)


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """[..., 3] directions a, b -> [..., 3, 3] the smallest rotation taking a onto b."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    axis = np.cross(a, b)
    cosine = np.sum(a * b, axis=-1)
    q = np.concatenate([axis, (1.0 + cosine)[..., None]], axis=-1)
    # opposite directions: a half turn about any axis perpendicular to a
    opposite = q[..., 3] < 1e-12
    if np.any(opposite):
        helper = np.where(np.abs(a[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
        perpendicular = np.cross(a, helper)
        q = np.where(opposite[..., None], np.concatenate([perpendicular, np.zeros_like(cosine)[..., None]], -1), q)
    return quaternion_matrices(q)


def slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical interpolation of [..., 4] unit quaternions at fractions t [...] (shortest arc)."""
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    angle = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(angle)
    near = sin < 1e-9
    w0 = np.where(near, 1.0 - t, np.sin((1.0 - t) * angle) / np.where(near, 1.0, sin))
    w1 = np.where(near, t, np.sin(t * angle) / np.where(near, 1.0, sin))
    out = w0 * q0 + w1 * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)
