"""The outputs' rest pose (``export.rest_pose``): the rig's own A pose, or a T pose the asset is re-bound to.

Every MPFB2 rig rests in MakeHuman's A pose (upper arms 47° below level, elbows bent, legs 8°
apart). Engines' humanoid tools (Unity's Humanoid avatar, Mixamo's auto-mapping) and VRM 1.0
(``tpose.md`` of the VRM specification: arms horizontal along X, feet, torso and head upright,
grounded at 0) expect a T pose. ``rest_pose="T"`` *re-binds* the asset to one:

* **The pose** (:func:`t_pose_rotations`), from the rig's humanoid map (no joint indices):
  each upper arm turns by the smallest rotation that points shoulder→elbow along ±x (level,
  straight to the side), each lower arm likewise elbow→wrist (the arm straight); hands and
  fingers follow their forearm. Each upper leg turns so that its ankle is straight under its hip
  joint (the A pose's 8° spread removed, the knee's small bend seen from the side kept), and
  each foot keeps its rest orientation (sole flat, toes forward). Spine, shoulders (clavicles,
  "relaxed, lowest" in VRM's words), neck and head stay. Straightening the legs lowers the feet
  (about 8 mm on the mean body), so the whole asset is lifted until its lowest vertex is as high
  as at rest.
* **The mesh** is the A-rest mesh posed by the rig's own linear blend skinning
  (:mod:`.skinning`, the skinning every exporter writes): ``v_T = Σ_j w_j M_j v_A`` with
  ``M_j = W_j · T(−h_A,j)``. The new rest heads are the posed joints; joints keep translation-only
  rest transforms (identity rotation, world-aligned axes, as morph's GLB and USD skeletons
  always have), so the inverse bind matrices follow from the heads alone.
* **Offsets** (expressions, shape keys) are re-expressed so that they add in the new rest as
  they did in the old one: ``δ_T = posed(v + δ) − posed(v) = Σ_j w_j R_j δ`` (linear in δ
  for linear blend skinning).
* **Clips** retargeted onto the A rest are re-expressed relative to the T rest
  (:meth:`Rebinding.clip`): each joint's world transform stays the same, so joints are where
  they were on the A-rest asset (exactly) and so is every vertex skinned by one joint or by joints
  the T pose turns alike. A vertex blended between joints the T pose turns differently (the
  shoulders, armpits, elbows, hips) moves differently, as re-binding any skinned mesh does:
  linear blend skinning of a re-bound mesh is not the old skinning (the tests measure it).

Written by hand: the step is a few lines of forward kinematics on morph's own skinning, which no
installed library offers in morph's conventions.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any, Mapping

import numpy as np

from ..errors import ConfigError
from .clip import AnimationTarget, Clip
from .rotations import matrix_quaternions, quaternion_matrices, rotation_between
from .skinning import _parents_first

__all__ = ["REST_POSES", "Rebinding", "t_pose_rotations", "rebinding", "rebound_target", "rebound_keys",
           "check_rest_pose"]

#: the values of ``export.rest_pose``: "A" (the rig's own rest), "T" (re-bound)
REST_POSES = ("A", "T")
_SIDES = ("left", "right")


def check_rest_pose(rest_pose: str, prior: Any, prior_name: str = "") -> str:
    """``rest_pose`` ("A" or "T") if ``prior`` can be exported in it, else ``ConfigError`` (one line).

    T needs a rigged prior with a humanoid map naming its arms and legs (``humanoid_bones``);
    a face prior such as ``ictface`` has no skeleton, so T is refused there rather than ignored
    (a file claiming a T rest it does not have would mislead every tool that reads it).
    """
    rest_pose = str(rest_pose)
    if rest_pose not in REST_POSES:
        raise ConfigError(f"export.rest_pose={rest_pose!r} is not a rest pose; use A (the rig's own) or T")
    if rest_pose == "A":
        return rest_pose
    from ..protocols import is_rigged

    name = prior_name or str(getattr(prior, "name", "") or type(prior).__name__)
    if not is_rigged(prior):
        raise ConfigError(f"export.rest_pose=T raises a skeleton's arms, but prior {name!r} has no skeleton; "
                          f"use export.rest_pose=A (the default) with it, or a rigged prior such as body")
    humanoid = dict(getattr(prior, "humanoid_bones", None) or {})
    missing = [f"{side}{bone}" for side in _SIDES for bone in ("UpperArm", "LowerArm", "Hand", "UpperLeg", "Foot")
               if humanoid.get(f"{side}{bone}") not in set(prior.topology.joint_names)]
    if missing:
        raise ConfigError(f"export.rest_pose=T needs the arm and leg bones of prior {name!r}'s humanoid map "
                          f"(humanoid_bones), which lacks {', '.join(missing[:4])}; use export.rest_pose=A")
    return rest_pose


def t_pose_rotations(target: AnimationTarget) -> np.ndarray:
    """[J, 3, 3] world rotation R_j of every joint in the T pose, relative to the rig's rest.

    See the module docstring; ``target.humanoid`` names the bones. A joint the rule does not
    name turns with its parent (local identity).
    """
    names = list(target.joint_names)
    index = {name: i for i, name in enumerate(names)}
    heads = np.asarray(target.rest_heads, dtype=np.float64)
    joint = {bone: index[name] for bone, name in target.humanoid.items() if name in index}
    aim: dict[int, tuple[int, str]] = {}  # joint -> (the joint its bone points at, how it is aimed)
    for side in _SIDES:
        for bone, child, rule in (("UpperArm", "LowerArm", "level"), ("LowerArm", "Hand", "level"),
                                  ("UpperLeg", "Foot", "under"), ("Foot", "", "keep")):
            if f"{side}{bone}" in joint:
                aim[joint[f"{side}{bone}"]] = (joint.get(f"{side}{child}", -1), rule)
    rotations = np.tile(np.eye(3), (len(names), 1, 1))
    for j in _parents_first(tuple(target.joint_parents)):
        parent = target.joint_parents[j]
        rotations[j] = rotations[parent] if parent >= 0 else np.eye(3)
        if j not in aim:
            continue
        child, rule = aim[j]
        if rule == "keep":  # the foot: sole flat and toes forward, whatever the leg did
            rotations[j] = np.eye(3)
            continue
        if child < 0:
            continue
        now = rotations[j] @ (heads[child] - heads[j])
        if rule == "level":  # straight to the side, horizontal
            wanted = np.array([np.sign(now[0]) or 1.0, 0.0, 0.0])
        else:  # the ankle under the hip joint: the sideways spread removed, the side view kept
            wanted = np.array([0.0, now[1], now[2]])
        if np.linalg.norm(now) > 1e-9 and np.linalg.norm(wanted) > 1e-9:
            rotations[j] = rotation_between(now, wanted) @ rotations[j]
    return rotations


def _skin(skin_joints: Any, skin_weights: Any) -> tuple[np.ndarray, np.ndarray]:
    joints = np.asarray(skin_joints, dtype=np.int64)
    weights = np.asarray(skin_weights, dtype=np.float64)
    return joints, weights / weights.sum(axis=1, keepdims=True)


@dataclass(frozen=True, eq=False)
class Rebinding:
    """One shape's re-binding from its rig's rest to another rest (the module docstring's ``M_j``).

    Attributes:
        rotations: [J, 3, 3] R_j, each joint's world rotation from the old rest to the new one.
        heads_from: [J, 3] the old rest heads (world, metres); heads_to: [J, 3] the new ones.
        skin_joints: [N, I] int64, skin_weights: [N, I] float64 (rows sum to 1): the skin.
    """

    rotations: np.ndarray
    heads_from: np.ndarray
    heads_to: np.ndarray
    skin_joints: np.ndarray
    skin_weights: np.ndarray

    @cached_property
    def _blended(self) -> tuple[np.ndarray, np.ndarray]:
        """Per vertex, ``Σ_j w_j M_j`` as a matrix [N, 3, 3] and a translation [N, 3] (M_j is affine)."""
        matrix = np.zeros((len(self.skin_joints), 3, 3))
        shift = np.zeros((len(self.skin_joints), 3))
        offset = self.heads_to - np.einsum("jab,jb->ja", self.rotations, self.heads_from)  # M_j x = R_j x + offset_j
        for slot in range(self.skin_joints.shape[1]):
            j, w = self.skin_joints[:, slot], self.skin_weights[:, slot]
            matrix += w[:, None, None] * self.rotations[j]
            shift += w[:, None] * offset[j]
        return matrix, shift

    def vertices(self, rest: np.ndarray) -> np.ndarray:
        """[N, 3] old-rest vertices -> [N, 3] new-rest vertices (linear blend skinning)."""
        matrix, shift = self._blended
        return np.einsum("nab,nb->na", matrix, np.asarray(rest, dtype=np.float64)) + shift

    def offsets(self, deltas: np.ndarray) -> np.ndarray:
        """[..., N, 3] offsets at the old rest (morph targets, shape keys) -> the same in the new rest:
        ``posed(v + δ) − posed(v)``."""
        deltas = np.asarray(deltas, dtype=np.float64)
        return np.matmul(self._blended[0], deltas[..., None])[..., 0]

    def clip(self, clip: Clip, joint_parents: tuple[int, ...]) -> Clip:
        """A clip on the old rest -> the clip on the new rest that puts every joint where it was.

        Local rotations ``L'_j = R_parent · L_j · R_jᵀ`` keep each joint's world rotation
        ``D_j · R_jᵀ`` relative to its new rest (``D_j · R_jᵀ · R_j = D_j``); the roots' travel
        loses the lift of their heads. An expressions-only clip is unchanged.
        """
        if not len(clip.joint_names):
            return clip
        rotations = self.rotations
        parent = np.stack([rotations[p] if p >= 0 else np.eye(3) for p in joint_parents])
        local = quaternion_matrices(clip.rotations)                          # [T, J, 3, 3]
        turned = np.einsum("jab,tjbc,jdc->tjad", parent, local, rotations)   # R_parent · L · Rᵀ
        roots = [j for j, p in enumerate(joint_parents) if p < 0]
        shift = (self.heads_from[roots] - self.heads_to[roots]).mean(axis=0)
        return replace(clip, rotations=matrix_quaternions(turned),
                       root_translation=np.asarray(clip.root_translation, dtype=np.float64) + shift)


def rebinding(target: AnimationTarget, rest_vertices: np.ndarray, skin_joints: Any, skin_weights: Any
              ) -> Rebinding:
    """The T re-binding of the shape ``target`` (its rig's rest heads) with ``rest_vertices`` [N, 3]
    (world, metres) and its skin (``skin_joints`` [N, I] int, ``skin_weights`` [N, I]).

    The lift that keeps the lowest vertex at its rest height (the feet on the ground) is part of
    the new heads.
    """
    rotations = t_pose_rotations(target)
    heads = np.asarray(target.rest_heads, dtype=np.float64)
    posed = np.empty_like(heads)
    for j in _parents_first(tuple(target.joint_parents)):  # forward kinematics of the pose
        parent = target.joint_parents[j]
        posed[j] = heads[j] if parent < 0 else posed[parent] + rotations[parent] @ (heads[j] - heads[parent])
    joints, weights = _skin(skin_joints, skin_weights)
    unlifted = Rebinding(rotations, heads, posed, joints, weights)
    rest = np.asarray(rest_vertices, dtype=np.float64)
    lift = max(float(rest[:, 2].min() - unlifted.vertices(rest)[:, 2].min()), 0.0)
    return replace(unlifted, heads_to=posed + np.array([0.0, 0.0, lift]))


def rebound_target(target: AnimationTarget, rebound: Rebinding, rest_vertices: np.ndarray) -> AnimationTarget:
    """``target`` at its new rest: the new heads, ``rest_pose="T"``, the leg length measured anew."""
    from .target import leg_length

    heads = rebound.heads_to
    return replace(target, rest_heads=heads, rest_pose="T",
                   leg_length=leg_length(heads, rest_vertices, target.joint_names, dict(target.humanoid)))


def rebound_keys(rebound: Rebinding | None, shape_keys: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """name -> [N, 3] shape keys re-expressed in the new rest (unchanged without a re-binding)."""
    if rebound is None:
        return {name: np.asarray(offsets) for name, offsets in shape_keys.items()}
    return {name: rebound.offsets(np.asarray(offsets, dtype=np.float64)).astype(np.float32)
            for name, offsets in shape_keys.items()}
