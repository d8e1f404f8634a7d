"""One finished asset as an animation target, and its posed vertices under a clip.

:func:`asset_target` describes a prior's rig at one shape (:class:`~.clip.AnimationTarget`);
:func:`posed_vertices` is what every animated output must show at a frame: expression offsets
added to the rest shape first, then linear blend skinning (:mod:`.skinning`) — the order glTF
(morph targets, then skin) and UsdSkel (blend shapes, then skinning) both use.
:func:`asset_at_rest` is the asset as every output writes it: in the rig's own rest, or re-bound
to a T pose (``export.rest_pose``, :mod:`.rest_pose`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Mapping, Sequence

import numpy as np
import torch

from ..arrays import as_numpy
from ..protocols import is_rigged
from .clip import AnimationTarget, Clip
from .rest_pose import Rebinding, check_rest_pose, rebinding, rebound_keys, rebound_target
from .skinning import joint_world_transforms, skin_vertices
from .target import animation_target

__all__ = ["asset_target", "posed_vertices", "rest_vertices", "RestAsset", "asset_at_rest"]


def rest_vertices(prior: Any, coefficients: torch.Tensor) -> np.ndarray:
    """[N, 3] float64 world vertices of ``prior`` at coefficients [K] (the bind pose)."""
    device = prior.bounds[0].device
    with torch.no_grad():
        return as_numpy(prior.vertices(torch.as_tensor(coefficients, dtype=torch.float32)[None].to(device))[0],
                        np.float64)


def asset_target(prior: Any, coefficients: torch.Tensor) -> AnimationTarget:
    """The :class:`~.clip.AnimationTarget` of ``prior`` at coefficients [K].

    A rigged prior's comes from the rig module's ``animation_target`` (rig name, rest pose,
    humanoid map) when it is installed, else from the protocol's facts alone (joint names,
    parents, rest heads, expression names, leg length). An unrigged prior's has no joints, only
    its expression names (a face capture can still drive it).
    """
    if is_rigged(prior):
        return animation_target(prior, coefficients)
    return AnimationTarget(joint_names=(), joint_parents=(), rest_heads=np.zeros((0, 3)),
                           expression_names=tuple(prior.topology.expression_names))


def posed_vertices(rest: np.ndarray, topology: Any, clip: Clip, target: AnimationTarget,
                   frames: Sequence[int] | None = None) -> np.ndarray:
    """[F, N, 3] world vertices of ``frames`` (default all) of ``clip`` on the rest shape [N, 3].

    Expression weights add ``topology.expression_deltas`` first; then the skin moves the result
    (an unrigged asset, or a clip without joints, only gets the expressions).
    """
    rest = np.asarray(rest, dtype=np.float64)
    frames = list(range(clip.num_frames)) if frames is None else [int(f) for f in frames]
    shapes = np.repeat(rest[None], len(frames), axis=0)
    if len(clip.expression_names):
        index = {name: e for e, name in enumerate(topology.expression_names)}
        deltas = as_numpy(topology.expression_deltas, np.float64)[[index[n] for n in clip.expression_names]]
        weights = np.asarray(clip.expression_weights, dtype=np.float64)[frames]
        shapes += np.einsum("fe,enc->fnc", weights, deltas)
    if not len(clip.joint_names):
        return shapes
    sub = Clip(fps=clip.fps, joint_names=clip.joint_names, rotations=np.asarray(clip.rotations)[frames],
               root_translation=np.asarray(clip.root_translation)[frames])
    world = joint_world_transforms(sub, target)
    joints, weights = as_numpy(topology.skin_joints, np.int64), as_numpy(topology.skin_weights, np.float64)
    weights = weights / weights.sum(axis=1, keepdims=True)
    if not len(clip.expression_names):
        return skin_vertices(rest, joints, weights, world, target.rest_heads)
    return np.concatenate([skin_vertices(shapes[f], joints, weights, world[f:f + 1], target.rest_heads)
                           for f in range(len(frames))])


@dataclass(frozen=True, eq=False)
class RestAsset:
    """One shape of a prior in the outputs' rest pose: what every writer and the viewer take.

    Attributes:
        rest_pose: "A" (the rig's own rest) or "T" (re-bound, :mod:`.rest_pose`).
        vertices: [N, 3] float64 rest vertices (world, z-up, metres).
        joints: [J, 3] float64 rest heads, or None for an unrigged prior.
        topology: the prior's topology with ``expression_deltas`` expressed in this rest.
        target: the :class:`~.clip.AnimationTarget` of this rest (its heads and ``rest_pose``).
        rig_target: the target at the rig's own rest, which motion readers and the retargeter
            read onto (:meth:`clip` then re-expresses their clip in this rest); ``target`` at A.
        rebinding: the re-binding from the rig's rest (None at the rig's own rest).
    """

    rest_pose: str
    vertices: np.ndarray
    joints: np.ndarray | None
    topology: Any
    target: AnimationTarget
    rig_target: AnimationTarget
    rebinding: Rebinding | None = None

    def shape_keys(self, shape_keys: Mapping[str, Any]) -> dict[str, np.ndarray]:
        """name -> [N, 3] shape keys taken at the rig's rest, re-expressed in this rest."""
        return rebound_keys(self.rebinding, shape_keys)

    def clip(self, clip: Clip) -> Clip:
        """A clip read onto the rig's own rest (``asset_target``) -> the same motion on this rest."""
        if self.rebinding is None:
            return clip
        return self.rebinding.clip(clip, tuple(self.target.joint_parents))


def asset_at_rest(prior: Any, coefficients: Any, rest_pose: str = "A", prior_name: str = "") -> RestAsset:
    """``prior`` at coefficients [K] in ``rest_pose`` ("A" or "T"; ``ConfigError`` where T cannot be)."""
    rest_pose = check_rest_pose(rest_pose, prior, prior_name)
    coefficients = torch.as_tensor(coefficients, dtype=torch.float32).reshape(-1)
    vertices = rest_vertices(prior, coefficients)
    target = asset_target(prior, coefficients)
    topology = prior.topology
    joints = np.asarray(target.rest_heads, dtype=np.float64) if len(target.joint_names) else None
    if rest_pose == "A":
        return RestAsset("A", vertices, joints, topology, target, target)
    rebound = rebinding(target, vertices, topology.skin_joints, topology.skin_weights)
    vertices = rebound.vertices(vertices)
    if topology.expression_deltas is not None and len(topology.expression_names):
        deltas = rebound.offsets(as_numpy(topology.expression_deltas, np.float64))
        topology = replace(topology, expression_deltas=torch.as_tensor(deltas, dtype=torch.float32))
    return RestAsset("T", vertices, rebound.heads_to.copy(), topology, rebound_target(target, rebound, vertices),
                     target, rebound)
