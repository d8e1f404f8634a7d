"""One retargeting core for every motion reader: a :class:`SourceMotion` -> a morph ``Clip``.

Method: *world-space rotation transfer relative to each skeleton's rest*, with a per-bone
rest-alignment rotation, and root motion scaled by the ratio of leg lengths.

1. Correspondence: a target joint takes the source joint of the same name; the remaining
   target joints with a humanoid bone take the source joint of that humanoid bone (both maps;
   a source without a map gets one from the known naming tables, :func:`guess_humanoid`).
2. Source forward kinematics gives each source joint's world rotation *relative to its rest*,
   ``D_s(t) = P_s(t) · O_s⁻¹`` (P: posed world orientation, O: rest world orientation of the
   joint's frame; so any source convention — BVH's identity rests, Blender's bone matrices —
   comes out the same).
3. A matched target joint gets ``D_t(t) = D_s(t) · C``, where C is the smallest rotation taking
   the target bone's rest direction onto the source bone's, for the limb segments (upper and
   lower arm and leg: from the joint to the next one down the limb, e.g. upperArm -> lowerArm,
   whose ends are the same anatomical joints in every rig); every other joint takes the C of its
   nearest aligned ancestor (a hand turns with its forearm; the spine's is the identity, since
   rigs disagree on where spine, toe and finger joints sit, and aligning those would tilt
   bones that are not posed differently at all). An A-pose target playing a T-pose source thus
   points its limbs where the source's point, frame by frame; with equal rest poses C is
   (nearly) the identity. An unmatched target joint keeps its rest pose relative to its parent
   (``D_t = D_parent``: local identity).
   3b. The trunk: the target's top spine joint turns so that its neck follows the source's
   neck relative to the hips (rigs split the spine into segments of different lengths;
   :func:`_fit_trunk`).
4. Local rotations in morph's convention (rest = identity, world-aligned axes):
   ``q_j = D_parent⁻¹ · D_j``.
5. Root motion: the target's hips follow the source's hips' displacement from rest, scaled by
   ``target leg length / source leg length`` (so a short body takes short steps and its feet
   do not slide); the clip's root translation is what puts the target's hips there.
6. Frame rate: the clip is resampled to ``fps`` (default: the source's) by slerp of the local
   rotations and linear interpolation of the root translation.

Chosen over copying local rotations (wrong whenever bone rest frames differ, e.g. Blender's
rolled bone axes vs BVH's identity rests, or T vs A) and over full-body IK (needs contact
labels a BVH does not carry); readers with IK targets (the MPFB2 walk cycle) re-solve their
limbs on the target afterwards (:mod:`morph.animation.ik`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from .clip import AnimationTarget, Clip
from ..rigs.humanoid import REQUIRED_HUMANOID_BONES, RIG_HUMANOID, guess_humanoid, humanoid_for
from .rotations import matrix_quaternions, quaternion_matrices, rotation_between
from .skinning import _parents_first, joint_world_transforms
from .timing import resample

__all__ = ["SourceMotion", "retarget", "correspondence", "source_world", "skeleton_leg_length"]


@dataclass(frozen=True, eq=False)
class SourceMotion:
    """Motion on a source skeleton, in morph's world frame (z-up, metres, front −y).

    Attributes:
        joint_names, joint_parents: S source joints (parents −1 for roots).
        rest_heads: [S, 3] float64 world rest positions of the joints.
        rest_orientations: [S, 3, 3] world rest frame of each joint (columns: its local axes);
            identity for BVH, Blender's bone matrices for MPFB2 rigs.
        rotations: [T, S, 4] quaternions (x, y, z, w): each joint's rotation relative to its
            rest, in its own rest frame (BVH channels, Blender pose-bone ``rotation``):
            posed world orientation ``P_j = P_parent · O_parent⁻¹ · O_j · R_j``.
        root_translation: [T, 3] metres, world: the root joints' heads' offset from rest.
        fps: frames per second of the source.
        humanoid: humanoid bone -> source joint name ({}: guessed from the known namings).
        leg_length: hips-to-ground height at rest in metres; the root scaling uses it with the
            target's ``leg_length`` when both are known (> 0), else hips-above-ankles on both
            skeletons (:func:`skeleton_leg_length`).
        source: provenance (file name and format).
    """

    joint_names: tuple[str, ...]
    joint_parents: tuple[int, ...]
    rest_heads: np.ndarray
    rest_orientations: np.ndarray
    rotations: np.ndarray
    root_translation: np.ndarray
    fps: float
    humanoid: Mapping[str, str] = field(default_factory=dict)
    leg_length: float = 0.0
    source: str = ""

    @property
    def num_frames(self) -> int:
        return int(self.rotations.shape[0])


def source_world(motion: SourceMotion) -> tuple[np.ndarray, np.ndarray]:
    """Source forward kinematics: (D [T, S, 3, 3] world rotations relative to rest,
    heads [T, S, 3] world joint positions)."""
    rest = np.asarray(motion.rest_orientations, dtype=np.float64)
    local = quaternion_matrices(motion.rotations)                       # [T, S, 3, 3]
    frames, count = local.shape[:2]
    posed = np.empty((frames, count, 3, 3))
    heads = np.empty((frames, count, 3))
    delta = np.empty((frames, count, 3, 3))
    for j in _parents_first(tuple(motion.joint_parents)):
        parent = motion.joint_parents[j]
        if parent == -1:
            posed[:, j] = rest[j] @ local[:, j]
            heads[:, j] = motion.rest_heads[j] + motion.root_translation
        else:
            posed[:, j] = posed[:, parent] @ (rest[parent].T @ rest[j]) @ local[:, j]
            heads[:, j] = heads[:, parent] + np.einsum("tab,b->ta", delta[:, parent],
                                                       motion.rest_heads[j] - motion.rest_heads[parent])
        delta[:, j] = posed[:, j] @ rest[j].T
    return delta, heads


def skeleton_leg_length(rest_heads: np.ndarray, joint_names: Sequence[str], humanoid: Mapping[str, str]) -> float:
    """Hips height above the ankles at rest (the humanoid feet's joints; without them the lowest
    joint): the leg measure of a skeleton without a mesh. Ankles, not toes or a ground-level
    root, because every rig puts its ankle joint at the same anatomical place."""
    heads = np.asarray(rest_heads, dtype=np.float64)
    names = list(joint_names)
    hips = names.index(humanoid["hips"]) if humanoid.get("hips") in names else 0
    feet = [names.index(humanoid[bone]) for bone in ("leftFoot", "rightFoot") if humanoid.get(bone) in names]
    ground = float(heads[feet, 2].mean()) if feet else float(heads[:, 2].min())
    return float(heads[hips, 2]) - ground


def _humanoid(names: Sequence[str], given: Mapping[str, str]) -> dict[str, str]:
    if given:
        return {bone: joint for bone, joint in given.items() if joint in set(names)}
    return guess_humanoid(names)[1]


def _partial_naming(names: Sequence[str]) -> str:
    """Why a source whose joints are a known naming's (``Hips``, ``Spine``) still matches nothing: the naming
    is recognised only with every required humanoid bone. "" when no known naming has any of the joints."""
    plain = [name.replace("|", ":").rsplit(":", 1)[-1] for name in names]
    best = max(((naming, humanoid_for(naming, plain)) for naming in RIG_HUMANOID), key=lambda item: len(item[1]))
    naming, found = best
    if not found:
        return ""
    missing = [bone for bone in REQUIRED_HUMANOID_BONES if bone not in found]
    known = ", ".join(f"{joint} ({bone})" for bone, joint in list(found.items())[:4])
    return (f": its joints {known} are {naming}'s names, but a naming is recognised only with all "
            f"{len(REQUIRED_HUMANOID_BONES)} required humanoid bones, and it lacks {', '.join(missing[:4])}"
            f"{' …' if len(missing) > 4 else ''}")


def correspondence(target: AnimationTarget, source_names: Sequence[str],
                   source_humanoid: Mapping[str, str]) -> dict[int, int]:
    """target joint index -> source joint index: exact names first, then through both humanoid maps."""
    source_index = {name: i for i, name in enumerate(source_names)}
    matched = {j: source_index[name] for j, name in enumerate(target.joint_names) if name in source_index}
    target_index = {name: i for i, name in enumerate(target.joint_names)}
    used = set(matched.values())
    for bone, joint in _humanoid(target.joint_names, target.humanoid).items():
        source_joint = source_humanoid.get(bone)
        j, s = target_index.get(joint), source_index.get(source_joint) if source_joint else None
        if j is not None and s is not None and j not in matched and s not in used:
            matched[j] = s
            used.add(s)
    return matched


#: the limb segments whose rest directions are aligned, and the joint each points to: their ends
#: are the same anatomical joints (shoulder, elbow, wrist, hip, knee, ankle) in every rig, so a
#: difference in direction is a difference in rest pose (T vs A), not in where a rig puts a joint
ALIGNED_SEGMENTS = {f"{side}{bone}": f"{side}{child}" for side in ("left", "right")
                    for bone, child in (("UpperArm", "LowerArm"), ("LowerArm", "Hand"),
                                        ("UpperLeg", "LowerLeg"), ("LowerLeg", "Foot"))}


def _alignments(target: AnimationTarget, motion: SourceMotion, matched: dict[int, int],
                target_humanoid: dict[str, str]) -> dict[int, np.ndarray]:
    """target joint -> C [3, 3], the rest-alignment rotation of step 3 of the module doc.

    Computed for :data:`ALIGNED_SEGMENTS`; every other joint takes its nearest aligned
    ancestor's (a hand turns with its forearm, toes with their foot; the spine's is the identity).
    """
    index = {name: i for i, name in enumerate(target.joint_names)}
    bones = {index[joint]: bone for bone, joint in target_humanoid.items() if joint in index}
    heads_t = np.asarray(target.rest_heads, dtype=np.float64)
    heads_s = np.asarray(motion.rest_heads, dtype=np.float64)
    out: dict[int, np.ndarray] = {}
    for j in _parents_first(tuple(target.joint_parents)):
        parent = target.joint_parents[j]
        out[j] = out[parent] if parent >= 0 else np.eye(3)
        child_bone = ALIGNED_SEGMENTS.get(bones.get(j, ""))
        child = index.get(target_humanoid.get(child_bone, "")) if child_bone else None
        if j not in matched or child is None or child not in matched:
            continue
        along_t, along_s = heads_t[child] - heads_t[j], heads_s[matched[child]] - heads_s[matched[j]]
        if np.linalg.norm(along_t) > 1e-9 and np.linalg.norm(along_s) > 1e-9:
            out[j] = rotation_between(along_t, along_s)
    return out


def _heads(delta: np.ndarray, parents: Sequence[int], rest_heads: np.ndarray) -> np.ndarray:
    """[T, J, 3] joint positions from world rotations relative to rest (roots at rest)."""
    heads = np.empty(delta.shape[:2] + (3,))
    for j in _parents_first(tuple(parents)):
        parent = parents[j]
        heads[:, j] = rest_heads[j] if parent < 0 else \
            heads[:, parent] + np.einsum("tab,b->ta", delta[:, parent], rest_heads[j] - rest_heads[parent])
    return heads


def _fit_trunk(delta_t: np.ndarray, target: AnimationTarget, motion: SourceMotion, matched: dict[int, int],
               target_humanoid: dict[str, str], source_humanoid: dict[str, str], delta_s: np.ndarray,
               heads_s: np.ndarray) -> int | None:
    """Step 3b: put the target's neck where the source's trunk bends it (in place, on delta_t).

    Rigs split the spine differently (CMU's three spine joints sit up to 14 cm from the Unreal
    mannequin's), so the same rotations on other segment lengths move the neck, and with it
    the head and arms, by about a centimetre. The neck's offset from the hips, in the hips'
    frame, changes by the source's; the target's top spine joint (the neck's parent) turns by
    the smallest rotation that brings its neck there. Children keep their world rotations."""
    names_t, names_s = list(target.joint_names), list(motion.joint_names)
    try:
        hips_t, neck_t = names_t.index(target_humanoid["hips"]), names_t.index(target_humanoid["neck"])
        hips_s, neck_s = names_s.index(source_humanoid["hips"]), names_s.index(source_humanoid["neck"])
    except (KeyError, ValueError):
        return None
    top = target.joint_parents[neck_t]
    if neck_t not in matched or hips_t not in matched or top < 0 or top == hips_t:
        return None
    rest_s = np.asarray(motion.rest_heads, dtype=np.float64)
    rest_t = np.asarray(target.rest_heads, dtype=np.float64)
    offset_s = np.einsum("tba,tb->ta", delta_s[:, hips_s], heads_s[:, neck_s] - heads_s[:, hips_s])
    change = offset_s - (rest_s[neck_s] - rest_s[hips_s])              # [T, 3] in the hips' rest frame
    scale = np.linalg.norm(rest_t[neck_t] - rest_t[hips_t]) / max(np.linalg.norm(rest_s[neck_s] - rest_s[hips_s]), 1e-9)
    heads = _heads(delta_t, target.joint_parents, rest_t)
    wanted = heads[:, hips_t] + np.einsum("tab,tb->ta", delta_t[:, hips_t], rest_t[neck_t] - rest_t[hips_t] + scale * change)
    turn = rotation_between(heads[:, neck_t] - heads[:, top], wanted - heads[:, top])
    delta_t[:, top] = turn @ delta_t[:, top]
    return top


def retarget(motion: SourceMotion, target: AnimationTarget, fps: float | None = None,
             root_scale: float | None = None) -> Clip:
    """The clip of ``motion`` on ``target`` (module docstring), at ``fps`` (default the source's).

    ``root_scale``: the factor on the hips' displacement (default: the leg-length ratio; 1.0
    for a source already scaled to the target, as the walk-cycle reader's is).
    """
    source_humanoid = _humanoid(motion.joint_names, motion.humanoid)
    target_humanoid = _humanoid(target.joint_names, target.humanoid)
    matched = correspondence(target, motion.joint_names, source_humanoid)
    if not matched:
        raise ValueError(f"no joint of {motion.source or 'the source'} matches the target rig "
                         f"{target.rig or ''} by name or humanoid bone{_partial_naming(motion.joint_names)}")
    delta_s, heads_s = source_world(motion)
    alignment = _alignments(target, motion, matched, target_humanoid)
    frames, count = motion.num_frames, len(target.joint_names)
    delta_t = np.empty((frames, count, 3, 3))
    local = np.empty((frames, count, 3, 3))
    for j in _parents_first(tuple(target.joint_parents)):
        parent = target.joint_parents[j]
        if j in matched:
            delta_t[:, j] = delta_s[:, matched[j]] @ alignment[j]
        else:
            delta_t[:, j] = delta_t[:, parent] if parent >= 0 else np.eye(3)
    turned = _fit_trunk(delta_t, target, motion, matched, target_humanoid, source_humanoid, delta_s, heads_s)
    for j in _parents_first(tuple(target.joint_parents)):  # unmatched joints follow their turned parents
        parent = target.joint_parents[j]
        if j not in matched and j != turned and parent >= 0:
            delta_t[:, j] = delta_t[:, parent]
    for j in range(count):
        parent = target.joint_parents[j]
        local[:, j] = delta_t[:, j] if parent < 0 else np.swapaxes(delta_t[:, parent], -1, -2) @ delta_t[:, j]
    rotations = matrix_quaternions(local)
    in_place = Clip(fps=motion.fps, joint_names=tuple(target.joint_names), rotations=rotations,
                    root_translation=np.zeros((frames, 3)), source=motion.source)
    root = _root_translation(motion, target, in_place, heads_s, source_humanoid, target_humanoid, matched, root_scale)
    clip = Clip(fps=motion.fps, joint_names=in_place.joint_names, rotations=rotations, root_translation=root,
                source=motion.source)
    return resample(clip, fps) if fps else clip


def _root_translation(motion: SourceMotion, target: AnimationTarget, clip: Clip, heads_s: np.ndarray,
                      source_humanoid: dict[str, str], target_humanoid: dict[str, str],
                      matched: dict[int, int], root_scale: float | None) -> np.ndarray:
    """[T, 3] root translation putting the target's hips at the source hips' scaled displacement."""
    names_t = list(target.joint_names)
    hips_t = names_t.index(target_humanoid["hips"]) if target_humanoid.get("hips") in names_t else \
        next(iter(sorted(matched)))
    hips_s = matched.get(hips_t, 0)
    if motion.leg_length and target.leg_length:  # both hips-to-ground
        source_leg, target_leg = motion.leg_length, target.leg_length
    else:  # one measure on both skeletons: hips above the ankles
        source_leg = skeleton_leg_length(motion.rest_heads, motion.joint_names, source_humanoid)
        target_leg = skeleton_leg_length(target.rest_heads, target.joint_names, target_humanoid)
    scale = target_leg / source_leg if source_leg > 1e-6 and target_leg > 1e-6 else 1.0
    scale = scale if root_scale is None else root_scale
    wanted = target.rest_heads[hips_t] + scale * (heads_s[:, hips_s] - motion.rest_heads[hips_s])
    unmoved = joint_world_transforms(clip, target)[:, hips_t, :3, 3]   # hips with zero root translation
    return wanted - unmoved
