"""Forward kinematics and linear blend skinning of a :class:`~morph.animation.clip.Clip`.

The one reference every animated output is compared with (Blender's evaluated mesh, UsdSkel's
skinned points, the previews): frames and conventions as in :mod:`morph.animation.clip`.
Plain numpy in float64: a clip has at most a few thousand frames and ~100 joints.
"""

from __future__ import annotations

import numpy as np

from .clip import AnimationTarget, Clip

__all__ = ["quaternion_matrices", "joint_world_transforms", "skin_vertices"]


def quaternion_matrices(quaternions: np.ndarray) -> np.ndarray:
    """[..., 4] quaternions (x, y, z, w), normalised here -> [..., 3, 3] rotation matrices."""
    q = np.asarray(quaternions, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def _parents_first(parents: tuple[int, ...]) -> list[int]:
    """Joint indices ordered so that every parent comes before its children."""
    order: list[int] = []
    placed = set()
    pending = list(range(len(parents)))
    while pending:
        rest = []
        for j in pending:
            if parents[j] == -1 or parents[j] in placed:
                order.append(j)
                placed.add(j)
            else:
                rest.append(j)
        if len(rest) == len(pending):
            raise ValueError(f"joint_parents {parents} contain a cycle")
        pending = rest
    return order


def joint_world_transforms(clip: Clip, target: AnimationTarget) -> np.ndarray:
    """[T, J, 4, 4] world transform W_j of every joint at every frame (module docstring of clip)."""
    if tuple(clip.joint_names) != tuple(target.joint_names):
        raise ValueError("the clip's joints must be the target's joints, in the same order")
    heads = np.asarray(target.rest_heads, dtype=np.float64)
    frames, count = clip.rotations.shape[:2]
    local = np.tile(np.eye(4), (frames, count, 1, 1))
    local[..., :3, :3] = quaternion_matrices(clip.rotations)
    world = np.empty_like(local)
    for j in _parents_first(tuple(target.joint_parents)):
        parent = target.joint_parents[j]
        if parent == -1:
            local[:, j, :3, 3] = heads[j] + clip.root_translation
            world[:, j] = local[:, j]
        else:
            local[:, j, :3, 3] = heads[j] - heads[parent]
            world[:, j] = world[:, parent] @ local[:, j]
    return world


def skin_vertices(rest_vertices: np.ndarray, skin_joints: np.ndarray, skin_weights: np.ndarray,
                  world: np.ndarray, rest_heads: np.ndarray) -> np.ndarray:
    """Linear blend skinning: [N, 3] rest vertices -> [T, N, 3] posed vertices (world, metres).

    skin_joints [N, I] int, skin_weights [N, I] (rows sum to 1), world [T, J, 4, 4] from
    :func:`joint_world_transforms`, rest_heads [J, 3]: the skinning matrix of joint j is
    ``W_j · T(−rest_heads[j])``.
    """
    rest = np.asarray(rest_vertices, dtype=np.float64)
    joints = np.asarray(skin_joints, dtype=np.int64)
    weights = np.asarray(skin_weights, dtype=np.float64)
    heads = np.asarray(rest_heads, dtype=np.float64)
    rotation = world[..., :3, :3]                                   # [T, J, 3, 3]
    translation = world[..., :3, 3] - np.einsum("tjab,jb->tja", rotation, heads)  # [T, J, 3]
    posed = np.zeros((world.shape[0],) + rest.shape)
    for slot in range(joints.shape[1]):
        j, w = joints[:, slot], weights[:, slot]
        moved = np.einsum("tnab,nb->tna", rotation[:, j], rest) + translation[:, j]
        posed += w[None, :, None] * moved
    return posed
