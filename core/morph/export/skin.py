"""Skin influences in glTF's layout: every influence kept, in sets of four.

glTF allows several JOINTS_n/WEIGHTS_n attribute sets; keeping them all matters: truncating
MakeHuman's 9 influences to 4 moved vertices by up to 19.5 mm under a random pose, against
0.0002 mm with all of them (OUTPUTS.md).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import InvalidMeshError
from ..arrays import as_numpy

__all__ = ["skin_influence_sets"]


def skin_influence_sets(skin_joints: Any, skin_weights: Any, num_joints: int,
                        multiple: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Pack per-vertex influences into glTF JOINTS_n/WEIGHTS_n layout (or USD's, ``multiple=1``).

    Args: skin_joints [N, I] int, skin_weights [N, I] float (rows sum to 1, zero-padded);
        multiple: the width is rounded up to a multiple of it (4 for glTF's sets, 1 for UsdSkel,
        whose ``elementSize`` is then the maximum number of influences of any vertex).
    Returns: joints [N, W] int64 and weights [N, W] float32 with W = multiple·⌈max influences /
    multiple⌉, sorted by decreasing weight, unused slots (weight 0, joint 0), rows summing to 1
    in float32.
    """
    joints = as_numpy(skin_joints, np.int64)
    weights = as_numpy(skin_weights, np.float64)
    if joints.shape != weights.shape or joints.ndim != 2:
        raise InvalidMeshError(f"skin_joints {joints.shape} and skin_weights {weights.shape} must both be [N, I]")
    if joints.size and (joints.min() < 0 or joints.max() >= num_joints):
        raise InvalidMeshError(f"skin_joints index joints 0..{num_joints - 1}, found "
                               f"{joints.min()}..{joints.max()}")
    if not np.isfinite(weights).all() or (weights < 0).any():
        raise InvalidMeshError("skin_weights must be finite and non-negative")
    dense = np.zeros((len(joints), num_joints))
    np.add.at(dense, (np.repeat(np.arange(len(joints)), joints.shape[1]), joints.reshape(-1)), weights.reshape(-1))
    totals = dense.sum(axis=1)
    unweighted = np.nonzero(totals <= 0)[0]
    if len(unweighted):
        raise InvalidMeshError(f"{len(unweighted)} vertices have no skin weight (first: vertex {unweighted[0]}); "
                               f"every vertex of a rigged prior needs weights summing to 1")
    width = multiple * max(1, math.ceil(int((dense > 0).sum(axis=1).max()) / multiple))
    if num_joints < width:
        dense = np.pad(dense, ((0, 0), (0, width - num_joints)))
    order = np.argsort(-dense, axis=1, kind="stable")[:, :width]
    packed = np.take_along_axis(dense, order, axis=1) / totals[:, None]
    order[packed == 0] = 0
    packed32 = packed.astype(np.float32)
    # Put the float32 rounding residue on the largest weight so each row sums to 1 in float32.
    packed32[:, 0] += (1.0 - packed32.astype(np.float64).sum(axis=1)).astype(np.float32)
    return order, packed32
