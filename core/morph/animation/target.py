"""The :class:`~morph.animation.clip.AnimationTarget` of one shape of a rigged prior.

``animation_target(prior, coeffs)`` is what ``morph animate`` hands every motion reader: the
prior's joint names and parents, the rest heads of *this* shape (``prior.joints(coeffs)``), and
the optional humanoid capability (:class:`morph.protocols.HumanoidPrior`: ``rig``,
``rest_pose``, ``humanoid_bones``). The leg length is measured, not stored: the height of the
hips joint's rest head above the shape's lowest vertex (the ground it stands on).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

from ..errors import ConfigError
from ..protocols import is_rigged
from .clip import AnimationTarget

__all__ = ["animation_target", "leg_length"]


def leg_length(rest_heads: np.ndarray, rest_vertices: np.ndarray | None, joint_names: Sequence[str],
               humanoid: dict[str, str]) -> float:
    """Hips-to-ground height in metres: the hips joint's rest head z minus the ground.

    rest_heads [J, 3], rest_vertices [N, 3] (world, z-up; None: the lowest joint is the ground).
    The hips joint is ``humanoid["hips"]``; without a map, the first root joint. 0.0 when the
    hips are not above the ground (an unknown leg length).
    """
    heads = np.asarray(rest_heads, dtype=np.float64)
    if not len(heads):
        return 0.0
    hips = humanoid.get("hips")
    index = list(joint_names).index(hips) if hips in joint_names else 0
    ground = float(np.min(rest_vertices[:, 2])) if rest_vertices is not None else float(heads[:, 2].min())
    return max(float(heads[index, 2]) - ground, 0.0)


def animation_target(prior, coeffs: torch.Tensor, expression_names: Sequence[str] | None = None
                     ) -> AnimationTarget:
    """The animation target of ``prior`` at ``coeffs`` ([K] or [1, K], the bounded coefficients).

    ``expression_names``: the names the asset's expression targets are exported under (default:
    the prior's ``topology.expression_names``). Raises ``ConfigError`` for an unrigged prior.
    """
    if not is_rigged(prior):
        raise ConfigError(f"prior {getattr(prior, 'name', prior)!r} has no skeleton: only a rigged prior "
                          f"(one with joints(coeffs) and skin weights) can be animated")
    coeffs = torch.as_tensor(coeffs).reshape(1, -1)
    topology = prior.topology
    with torch.no_grad():
        device = prior.bounds[0].device
        coeffs = coeffs.to(device=device, dtype=prior.bounds[0].dtype)
        heads = prior.joints(coeffs)[0].detach().cpu().double().numpy()
        vertices = prior.vertices(coeffs)[0].detach().cpu().double().numpy()
    humanoid = dict(getattr(prior, "humanoid_bones", None) or {})
    names = tuple(topology.joint_names)
    return AnimationTarget(
        joint_names=names, joint_parents=tuple(int(p) for p in topology.joint_parents), rest_heads=heads,
        rig=str(getattr(prior, "rig", "") or ""), rest_pose=str(getattr(prior, "rest_pose", "") or ""),
        humanoid=humanoid,
        expression_names=tuple(expression_names if expression_names is not None else topology.expression_names),
        leg_length=leg_length(heads, vertices, names, humanoid))
