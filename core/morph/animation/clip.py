"""Motion clips in morph's own terms: what every motion reader produces and every writer takes.

A :class:`Clip` animates one finished asset. It is already retargeted: its joints are the
asset's joints (same names, same order as ``MeshTopology.joint_names``), its rotations are in
the convention morph's GLB skeleton uses, and its expression weights name the asset's
expression targets. Readers (BVH, the MPFB2 walk cycle, anny's FK poses, glTF animations, Live
Link Face CSV) turn a file into a ``Clip`` for a given :class:`AnimationTarget`; writers (GLB,
USD, previews) never look at the source file.

Frames and conventions (world = morph's asset frame: right-handed, z-up, metres, front −y):

* The rest pose is the asset's bind pose: every joint's rest rotation is the identity and its
  rest head is ``AnimationTarget.rest_heads[j]`` (world). This is exactly how ``mesh.glb``
  stores the skeleton (joint nodes with translations only).
* ``rotations[t, j]`` is joint j's *local* rotation, a unit quaternion (x, y, z, w) — glTF's
  order — about its rest head, expressed in the rest (world-aligned) axes. The world transform
  of joint j at frame t is ``W_j = W_parent · T(rest_heads[j] − rest_heads[parent]) · R(q_tj)``
  (for a root: ``T(root_translation[t]) · T(rest_heads[j]) · R(q_tj)``), and linear blend
  skinning moves a rest vertex v to ``Σ_j w_j · W_j · T(−rest_heads[j]) · v``.
* ``root_translation[t]`` is an offset in metres (world) added to every root joint's rest head
  (the hips travel); zeros for an in-place clip.
* ``expression_weights[t, e]`` is the weight of ``expression_names[e]`` (one of the asset's
  export target names) at frame t, usually in [0, 1].
* Frame t is at time ``t / fps`` seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

__all__ = ["Clip", "AnimationTarget"]


@dataclass(frozen=True, eq=False)
class AnimationTarget:
    """The asset a clip is made for: its rig at this shape, and its expression targets.

    Attributes:
        joint_names: J names, as in the asset's ``MeshTopology.joint_names``.
        joint_parents: J parent indices (−1 for a root).
        rest_heads: [J, 3] float64 world positions of the joints at rest for this shape.
        rig: the rig's name (e.g. ``"game_engine"``, ``"cmu_mb"``, ``"anny"``), "" if unknown.
        rest_pose: ``"T"`` or ``"A"`` (the arms' rest pose), "" if unknown.
        humanoid: standard humanoid bone name (VRM 1.0 / Unity: ``hips``, ``leftUpperLeg``, …)
            -> this rig's joint name; empty when the prior gives no map.
        expression_names: the asset's exported expression target names (may be empty).
        leg_length: hips-to-ground height in metres of this shape at rest (for scaling root
            motion from a source skeleton with other proportions).
    """

    joint_names: tuple[str, ...]
    joint_parents: tuple[int, ...]
    rest_heads: np.ndarray
    rig: str = ""
    rest_pose: str = ""
    humanoid: Mapping[str, str] = field(default_factory=dict)
    expression_names: tuple[str, ...] = ()
    leg_length: float = 0.0


@dataclass(frozen=True, eq=False)
class Clip:
    """A retargeted clip for one :class:`AnimationTarget` (see the module docstring for frames).

    Attributes:
        fps: frames per second (> 0).
        joint_names: J names, equal to the target's ``joint_names`` (empty: no skeletal motion).
        rotations: [T, J, 4] float64 unit quaternions (x, y, z, w), local, rest = identity.
        root_translation: [T, 3] float64 metres, world, added to the root joints' rest heads.
        expression_names: E names of the asset's expression targets driven by the clip.
        expression_weights: [T, E] float64 weights.
        source: where the clip came from (a file name and format, for provenance).
    """

    fps: float
    joint_names: tuple[str, ...] = ()
    rotations: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 4)))
    root_translation: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    expression_names: tuple[str, ...] = ()
    expression_weights: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    source: str = ""

    @property
    def num_frames(self) -> int:
        """T: frames of the skeletal part, else of the expression part."""
        if len(self.joint_names):
            return int(self.rotations.shape[0])
        return int(self.expression_weights.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return max(self.num_frames - 1, 0) / self.fps

    @property
    def times(self) -> np.ndarray:
        """[T] float64 seconds of each frame."""
        return np.arange(self.num_frames, dtype=np.float64) / self.fps
