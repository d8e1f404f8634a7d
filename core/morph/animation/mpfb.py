"""MPFB2 motion: the walk-cycle JSON (Bézier F-curves + IK) and anny's FK pose files.

Walk cycle (``anny/data/mpfb2/walkcycles/*.json``): ``metadata`` (``rig``: the source rig,
``default_no_toes``; ``leg_length``, ``arm_length``) and ``animation_data``: bone -> frame ->
channel (``location``, ``rotation_euler``, ``scale``) -> ``values`` [3] and per-index Blender
keyframe ``metadata`` (interpolation, handles). Evaluated with Blender's own F-curve and pose
math (:mod:`morph.animation.blender`), at 24 fps (Blender's default; the file states none).

The IK helper bones are not in anny's rig files: MPFB2 adds them in code. Their rest placement
is derived here from what the keyframes require (checked numerically: with it, each stance
foot stays put while the root travels, and one cycle's foot and root advances agree, 0.785 m):

* ``<side>_foot_ik``: the foot bone's rest frame (head at the ankle, ``foot.L/R``'s head,
  tail and roll), not parented: world-space targets for the ankle, and the foot's orientation.
* ``<side>_knee_ik``: a bone pointing straight down whose head is ``KNEE_POLE_DISTANCE`` in
  front of the knee (``lowerleg01`` head), not parented: the knee's pole target.
* ``<side>_hand_ik``: the wrist bone's rest frame (head at the wrist), parented to ``root``
  (its keys loop without the stride): targets for the wrist and the hand's orientation.
* ``<side>_elbow_ik``: a bone pointing straight down whose head is ``ELBOW_POLE_DISTANCE``
  behind the elbow (``lowerarm01`` head), parented to ``root``: the elbow's pole target.
* ``root``'s location is applied in its rest frame *levelled* (the bone turned horizontal): on
  MPFB2's base mesh the root bone (a belly vertex -> the pelvis joint) tilts 3°, and the file's
  travel along it (0.785 m a cycle) would then climb 4 cm per cycle, lifting the hips until the
  stance leg cannot reach its planted foot (measured: the stance foot hung 3-8 cm above the
  ground late in the cycle); levelled, the root keeps the file's ±2 cm bob and travels like
  the feet do (0.785 m a cycle, 1 cm rise).

Legs and arms are solved with :func:`morph.animation.ik.two_bone_ik` (upper bones
``upperleg01``/``upperarm01``, lower ``lowerleg01``/``lowerarm01``; the twist bones follow);
the rest of the body is FK. The result is retargeted onto the target
(:mod:`morph.animation.retarget`) and the legs are solved again *on the target*, with ankle and
pole targets moved by the walk's displacements scaled to the target's leg, so its feet stay
planted on a body of any height: locations scale by ``target hip-to-ankle length / metadata
leg_length`` (the file's ``leg_length`` read as the hip-to-ankle length of the body it was made
on: 0.76 m, against 0.80 m measured on MPFB2's base mesh, which fits the smaller body the cycle
was recorded on; MPFB2's code that applies it is not in anny). In stance (the foot's IK target slower than
``STANCE_SPEED``, blended out up to twice that) the lower of the target's own ankle and toe
joints is then put at its rest height, the leg solved again: the file's stance feet float 0.8-2
cm (at its scale) and a foot of other proportions pivots about another ball, which on a 2.5 m
body lifted the stance foot up to 3.7 cm; where the leg cannot reach the planted foot, the
hips come down by what it lacks. The cycle loops (``cycles``): the root advances by the level
part of its per-cycle travel, the world-space IK targets by the same stride, the root-parented
ones not at all, rotations repeat; so cycle n is cycle 0 n strides ahead.

FK poses (``anny/data/mpfb2/poses/<rig>_fk/*.json``): ``skeleton_type`` (the rig),
``bone_rotations`` (bone -> Blender XYZ Euler, pose space), ``bone_translations``: a
one-frame clip (``frames`` repeats it).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Mapping

import numpy as np

from ..errors import InputFileError
from ..io.motion import MotionFile, as_motion_file
from .blender import BlenderRig, FCurve, load_mpfb_rig, mpfb_rig_path
from .clip import AnimationTarget, Clip
from ..rigs.humanoid import humanoid_for
from .ik import two_bone_ik
from .retarget import SourceMotion, retarget
from .timing import resample
from .rotations import euler_matrices, matrix_quaternions, quaternion_matrices
from .skinning import _parents_first, joint_world_transforms

__all__ = ["read_walk_cycle", "read_fk_pose", "walk_cycle_source", "stance_weights", "WALK_FPS", "STANCE_SPEED",
           "KNEE_POLE_DISTANCE", "ELBOW_POLE_DISTANCE"]

WALK_FPS = 24.0
#: a foot is in stance while its IK target moves slower than this (m/s at the file's scale;
#: measured on the walk cycle: 0.01-0.10 m/s in stance, up to 1.9 m/s in swing, the root 0.5 m/s)
STANCE_SPEED = 0.15
KNEE_POLE_DISTANCE = 0.5   # metres in front of the knee
ELBOW_POLE_DISTANCE = 0.5  # metres behind the elbow
_FORWARD = np.array([0.0, -1.0, 0.0])
_DOWN = np.array([0.0, 0.0, -0.1])
_SIDES = {"left": ".L", "right": ".R"}


@lru_cache(maxsize=4)
def _rig(name: str) -> BlenderRig:
    path = mpfb_rig_path(name)
    if not path.is_file():
        raise InputFileError(f"MPFB2 rig {name!r} is not in anny's data ({path}); use one of "
                             f"default, default_no_toes, game_engine, mixamo, cmu_mb")
    return load_mpfb_rig(path)


def _fcurves(path: Path, animation: Mapping) -> dict[tuple[str, str, int], FCurve]:
    """(bone, channel, index) -> F-curve, from the file's per-frame layout."""
    keys: dict[tuple[str, str, int], list] = {}
    for bone, frames in animation.items():
        for frame, channels in frames.items():
            for channel, entry in channels.items():
                where = f"animation_data.{bone}.{frame}.{channel}"
                try:
                    number = float(frame)
                    values, metadata = entry["values"], entry["metadata"]
                    for index, (value, meta) in enumerate(zip(values, metadata, strict=True)):
                        keys.setdefault((bone, channel, index), []).append(
                            (number, float(value), tuple(map(float, meta["handle_left"])),
                             tuple(map(float, meta["handle_right"])), str(meta.get("interpolation", "BEZIER"))))
                except (KeyError, TypeError, ValueError) as error:
                    raise InputFileError(f"{path}: {where} is malformed ({type(error).__name__}: {error}); each "
                                         f"channel needs values [3] and metadata [3] with handle_left/handle_right") \
                        from None
    curves = {}
    for key, rows in keys.items():
        rows.sort()
        curves[key] = FCurve(frames=np.array([r[0] for r in rows]), values=np.array([r[1] for r in rows]),
                             handles_left=np.array([r[2] for r in rows]), handles_right=np.array([r[3] for r in rows]),
                             interpolations=tuple(r[4] for r in rows))
    return curves


def _helpers(rig: BlenderRig) -> dict[str, tuple[np.ndarray, np.ndarray, str]]:
    """IK helper bone -> (rest frame [3, 3], rest head [3], parent bone or "") (module docstring)."""
    from .blender import bone_matrix

    out = {}
    for side, suffix in _SIDES.items():
        foot, wrist = rig.index(f"foot{suffix}"), rig.index(f"wrist{suffix}")
        knee = rig.heads[rig.index(f"lowerleg01{suffix}")] + KNEE_POLE_DISTANCE * _FORWARD
        elbow = rig.heads[rig.index(f"lowerarm01{suffix}")] - ELBOW_POLE_DISTANCE * _FORWARD
        out[f"{side}_foot_ik"] = (rig.rest[foot, :3, :3], rig.heads[foot], "")
        out[f"{side}_knee_ik"] = (bone_matrix(knee, knee + _DOWN, 0.0), knee, "")
        out[f"{side}_hand_ik"] = (rig.rest[wrist, :3, :3], rig.heads[wrist], "root")
        out[f"{side}_elbow_ik"] = (bone_matrix(elbow, elbow + _DOWN, 0.0), elbow, "root")
    return out


def _channels(curves, bone: str, channel: str, frames: np.ndarray, period: tuple[float, float],
              scale: float = 1.0, rest_frame: np.ndarray | None = None,
              advance_world: np.ndarray | None = None) -> np.ndarray | None:
    """[T, 3] values of a bone's channel at looped ``frames`` (None: not animated).

    A location advances by its change over one cycle per cycle; with the bone's ``rest_frame``
    (local -> world) only the horizontal part of that advance is kept, so repeated cycles do not
    climb (the file's root travels along its bone's 3° tilt on MPFB2's base mesh: +4 cm a cycle);
    ``advance_world`` (file units, world) replaces it: world-space IK targets travel with the
    root, so every cycle repeats the first one a stride ahead (the file's knee poles drift 13 cm
    sideways over its cycle, which would otherwise accumulate).
    """
    if not any((bone, channel, i) in curves for i in range(3)):
        return None
    start, end = period
    cycle = np.floor((frames - start) / (end - start) + 1e-9)
    local = frames - cycle * (end - start)
    default = 1.0 if channel == "scale" else 0.0
    out = np.full((len(frames), 3), default)
    advance = np.zeros(3)
    for i in range(3):
        curve = curves.get((bone, channel, i))
        if curve is None:
            continue
        out[:, i] = curve(local)
        advance[i] = curve(np.array([end]))[0] - curve(np.array([start]))[0]
    if channel == "location":  # the travel of one cycle, added per cycle
        if advance_world is not None and rest_frame is not None:
            advance = rest_frame.T @ advance_world
        elif rest_frame is not None:
            world = rest_frame @ advance
            advance = rest_frame.T @ np.array([world[0], world[1], 0.0])
        out += cycle[:, None] * advance
    return out * scale


def _levelled(frame: np.ndarray) -> np.ndarray:
    """``frame`` [3, 3] turned by the smallest rotation that makes its y axis (the bone) horizontal."""
    from .rotations import rotation_between

    along = frame[:, 1]
    level = np.array([along[0], along[1], 0.0])
    return rotation_between(along, level) @ frame if np.linalg.norm(level) > 1e-6 else frame


def _blender_deltas(rig: BlenderRig, rotation: np.ndarray, root_location: np.ndarray,
                    overrides: Mapping[int, np.ndarray], level_root: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """FK in world-aligned terms: (D [T, B, 3, 3] world rotation of each bone relative to rest,
    heads [T, B, 3]). ``rotation`` [T, B, 3, 3]: pose-bone basis rotations (bone-local); a
    bone in ``overrides`` takes that world rotation instead. Blender's ``P_b = P_p · R_p⁻¹R_b · B_b``
    is ``D_b = D_p · R_b B_b R_bᵀ``."""
    frames, count = rotation.shape[:2]
    rest = rig.rest[:, :3, :3]
    delta = np.empty((frames, count, 3, 3))
    heads = np.empty((frames, count, 3))
    for b in _parents_first(rig.parents):
        parent = rig.parents[b]
        local = rest[b] @ rotation[:, b] @ rest[b].T
        if parent < 0:
            delta[:, b] = overrides.get(b, local)
            frame = _levelled(rest[b]) if level_root else rest[b]  # the walk's root: module docstring
            heads[:, b] = rig.heads[b] + root_location @ frame.T
        else:
            delta[:, b] = overrides[b] if b in overrides else delta[:, parent] @ local
            heads[:, b] = heads[:, parent] + np.einsum("tab,b->ta", delta[:, parent], rig.heads[b] - rig.heads[parent])
    return delta, heads


def _to_source(rig: BlenderRig, delta: np.ndarray, heads: np.ndarray, fps: float, source: str,
               rig_name: str) -> SourceMotion:
    local = np.array(delta)
    for b, parent in enumerate(rig.parents):
        if parent >= 0:
            local[:, b] = np.swapaxes(delta[:, parent], -1, -2) @ delta[:, b]
    roots = [b for b, p in enumerate(rig.parents) if p < 0]
    return SourceMotion(joint_names=rig.names, joint_parents=rig.parents, rest_heads=rig.heads,
                        rest_orientations=np.tile(np.eye(3), (len(rig.names), 1, 1)),
                        rotations=matrix_quaternions(local), root_translation=heads[:, roots[0]] - rig.heads[roots[0]],
                        fps=fps, humanoid=humanoid_for(rig_name, rig.names), source=source)


def _hip_to_ankle(heads: np.ndarray, names, humanoid: Mapping[str, str]) -> float:
    index = list(names).index
    return float(np.mean([np.linalg.norm(heads[index(humanoid[f"{side}Foot"])] - heads[index(humanoid[f"{side}UpperLeg"])])
                          for side in _SIDES]))


def walk_cycle_source(source: Path | MotionFile, scale: float = 1.0, cycles: int = 1) -> tuple[SourceMotion, dict]:
    """The walk cycle on its own rig (MPFB2's base mesh), locations times ``scale``.

    Returns the motion and its IK goals: ``{"<side>_ankle"|"<side>_knee_pole": [T, 3]}`` world,
    and ``"period"``: the cycle's length in frames.
    """
    motion = as_motion_file(source, "mpfb_walk")
    path, data = motion.path, motion.content
    animation, metadata = data.get("animation_data"), data.get("metadata", {})
    if not isinstance(animation, dict) or not animation:
        raise InputFileError(f"{path}: no animation_data; give an MPFB2 walk cycle (anny/data/mpfb2/walkcycles)")
    rig_name = str(metadata.get("rig", "default_no_toes"))
    rig = _rig(rig_name)
    curves = _fcurves(path, animation)
    all_frames = np.concatenate([c.frames for c in curves.values()])
    period = (float(all_frames.min()), float(all_frames.max()))
    if period[1] <= period[0]:
        raise InputFileError(f"{path}: the keyframes span one frame ({period[0]}); a cycle needs at least two")
    frames = np.arange(period[0], period[0] + cycles * (period[1] - period[0]) + 0.5)
    count = len(rig.names)
    unknown = [bone for bone in animation if bone not in rig.names and bone not in _helpers(rig)]
    if unknown:
        raise InputFileError(f"{path}: animation_data animates {unknown[0]!r}, which is neither a bone of rig "
                             f"{rig_name!r} nor an IK helper; fix metadata.rig or the bone name")
    rotation = np.tile(np.eye(3), (len(frames), count, 1, 1))
    for b, name in enumerate(rig.names):
        euler = _channels(curves, name, "rotation_euler", frames, period)
        if euler is not None:
            rotation[:, b] = euler_matrices(euler[:, ::-1], "ZYX")
    root_frame = _levelled(rig.rest[0, :3, :3])
    root_location = _channels(curves, rig.names[0], "location", frames, period, scale, root_frame)
    root_location = np.zeros((len(frames), 3)) if root_location is None else root_location
    one_cycle = _channels(curves, rig.names[0], "location", np.array(period), period, 1.0, root_frame)
    stride = np.zeros(3) if one_cycle is None else root_frame @ (one_cycle[1] - one_cycle[0])
    stride[2] = 0.0  # the root's world advance per cycle, level
    delta, heads = _blender_deltas(rig, rotation, root_location, {}, level_root=True)
    goals, overrides = {}, {}
    for side, suffix in _SIDES.items():
        for limb, (upper, lower, end, target, pole, bend) in {
                "leg": ("upperleg01", "lowerleg01", "foot", "foot_ik", "knee_ik", _FORWARD),
                "arm": ("upperarm01", "lowerarm01", "wrist", "hand_ik", "elbow_ik", -_FORWARD)}.items():
            positions, orientations = {}, {}
            for helper in (target, pole):
                frame_rest, head_rest, parent = _helpers(rig)[f"{side}_{helper}"]
                # a target parented to the root travels with it: no advance of its own
                location = _channels(curves, f"{side}_{helper}", "location", frames, period, scale,
                                     frame_rest, np.zeros(3) if parent else stride)
                euler = _channels(curves, f"{side}_{helper}", "rotation_euler", frames, period)
                offset = 0.0 if location is None else location @ frame_rest.T
                basis = np.eye(3) if euler is None else euler_matrices(euler[:, ::-1], "ZYX")
                local = frame_rest @ basis @ frame_rest.T
                if parent:
                    p = rig.index(parent)
                    positions[helper] = heads[:, p] + np.einsum("tab,tb->ta", delta[:, p], head_rest - rig.heads[p] + offset)
                    orientations[helper] = delta[:, p] @ local
                else:
                    positions[helper] = head_rest + offset
                    orientations[helper] = np.broadcast_to(local, (len(frames), 3, 3))
            u, l, e = (rig.index(f"{bone}{suffix}") for bone in (upper, lower, end))
            upper_rotation, lower_rotation, _ = two_bone_ik(heads[:, u], rig.heads[u], rig.heads[l], rig.heads[e],
                                                           positions[target], positions[pole], bend)
            overrides.update({u: upper_rotation, l: lower_rotation, e: np.array(orientations[target])})
            if limb == "leg":
                goals["period"] = int(round(period[1] - period[0]))
                goals[f"{side}_ankle"] = positions[target]
                goals[f"{side}_knee_pole"] = positions[pole]
    delta, heads = _blender_deltas(rig, rotation, root_location, overrides, level_root=True)
    return _to_source(rig, delta, heads, WALK_FPS, f"{Path(path).name} (MPFB2 walk cycle)", rig_name), goals


def read_walk_cycle(source: Path | MotionFile, target: AnimationTarget, cycles: int = 1,
                    fps: float | None = None) -> Clip:
    """The walk cycle (a path or its :class:`~morph.io.motion.MotionFile`) on ``target``: retargeted, legs
    re-solved on the target (module docstring)."""
    file = as_motion_file(source, "mpfb_walk")
    path, data = file.path, file.content
    file_leg = float(data.get("metadata", {}).get("leg_length", 0.0) or 0.0)
    humanoid = dict(target.humanoid)
    needed = [f"{side}{bone}" for side in _SIDES for bone in ("UpperLeg", "LowerLeg", "Foot")]
    if any(bone not in humanoid for bone in needed):
        raise InputFileError(f"{path}: the target rig {target.rig or ''} has no humanoid leg bones; the walk cycle "
                             f"needs a humanoid map (upperLeg/lowerLeg/foot) on the prior")
    target_leg = _hip_to_ankle(target.rest_heads, target.joint_names, humanoid)
    scale = target_leg / file_leg if file_leg > 0 else 1.0
    motion, goals = walk_cycle_source(file, scale=scale, cycles=cycles)
    clip = retarget(motion, target, root_scale=1.0)
    clip = _solve_legs_on_target(clip, target, motion, goals, scale)
    return clip if fps is None else resample(clip, fps)


def stance_weights(goal: np.ndarray, scale: float, period: int, fps: float = WALK_FPS) -> np.ndarray:
    """[T] 1 while a foot's IK target is still (horizontal speed below ``STANCE_SPEED`` m/s at the
    file's scale), 0 above twice that, linear between: how much the contact is planted. The
    cycle is ``period`` frames long; speeds wrap around it, so every cycle plants alike."""
    step = np.linalg.norm(np.diff(goal[:period + 1, :2], axis=0), axis=1) * fps / max(scale, 1e-9)  # [period]
    speed = np.maximum(step, np.roll(step, 1))            # frame f: the steps into and out of it
    weights = np.clip((2 * STANCE_SPEED - speed) / STANCE_SPEED, 0.0, 1.0)
    return weights[np.arange(len(goal)) % period]


def _solve_legs_on_target(clip: Clip, target: AnimationTarget, motion: SourceMotion, goals: dict,
                          scale: float) -> Clip:
    """Two-bone IK of both legs on the target: ankles and knee poles at the walk's displacements,
    then the stance contact planted (module docstring)."""
    names = list(target.joint_names)
    world = joint_world_transforms(clip, target)
    delta, heads = world[..., :3, :3], world[..., :3, 3]
    source_index = list(motion.joint_names).index
    limbs = {}
    for side, suffix in _SIDES.items():
        hip, knee, foot = (names.index(target.humanoid[f"{side}{bone}"]) for bone in ("UpperLeg", "LowerLeg", "Foot"))
        ankle_goal = target.rest_heads[foot] + goals[f"{side}_ankle"] - motion.rest_heads[source_index(f"foot{suffix}")]
        pole = target.rest_heads[knee] + goals[f"{side}_knee_pole"] - motion.rest_heads[source_index(f"lowerleg01{suffix}")]
        limbs[side] = (hip, knee, foot, ankle_goal, pole)
    solved = _with_legs(clip, target, delta, heads, limbs)
    # plant: in stance, the lower of the target's own ankle and toes goes to its rest height
    posed = joint_world_transforms(solved, target)[..., :3, 3]
    for side, (hip, knee, foot, ankle_goal, pole) in limbs.items():
        contacts = [foot] + [names.index(target.humanoid[f"{side}Toes"])] if f"{side}Toes" in target.humanoid \
            else [foot]
        above = np.min([posed[:, j, 2] - target.rest_heads[j, 2] for j in contacts], axis=0)
        ankle_goal = ankle_goal.copy()
        ankle_goal[:, 2] -= stance_weights(goals[f"{side}_ankle"], scale, goals["period"]) * above
        limbs[side] = (hip, knee, foot, ankle_goal, pole)
    # a planted foot the leg cannot reach lowers the hips (the walk's pelvis height is the
    # authoring body's; a body of other proportions may need its knees to give a little)
    drop = np.zeros(len(heads))
    for side, (hip, knee, foot, ankle_goal, pole) in limbs.items():
        reach = (np.linalg.norm(target.rest_heads[knee] - target.rest_heads[hip])
                 + np.linalg.norm(target.rest_heads[foot] - target.rest_heads[knee])) * (1 - 1e-4)
        to_goal = ankle_goal - heads[:, hip]
        gap = np.sum(to_goal ** 2, axis=1) - reach ** 2                     # > 0: out of reach
        lowest = -to_goal[:, 2] - np.sqrt(np.maximum(to_goal[:, 2] ** 2 - gap, 0.0))
        stance = stance_weights(goals[f"{side}_ankle"], scale, goals["period"])
        drop = np.maximum(drop, np.where(gap > 0, lowest, 0.0) * stance)
    if drop.any():
        root = clip.root_translation.copy()
        root[:, 2] -= drop
        clip = Clip(fps=clip.fps, joint_names=clip.joint_names, rotations=clip.rotations, root_translation=root,
                    source=clip.source)
        world = joint_world_transforms(clip, target)
        delta, heads = world[..., :3, :3], world[..., :3, 3]
    return _with_legs(clip, target, delta, heads, limbs)


def _with_legs(clip: Clip, target: AnimationTarget, delta: np.ndarray, heads: np.ndarray, limbs: dict) -> Clip:
    """``clip`` with each leg of ``limbs`` (hip, knee, foot, ankle goal, pole) solved by IK; the
    feet keep their world rotations, every other joint its local rotation."""
    overrides = {}
    for hip, knee, foot, ankle_goal, pole in limbs.values():
        upper, lower, _ = two_bone_ik(heads[:, hip], target.rest_heads[hip], target.rest_heads[knee],
                                      target.rest_heads[foot], ankle_goal, pole, _FORWARD)
        overrides.update({hip: upper, knee: lower, foot: np.array(delta[:, foot])})
    local = quaternion_matrices(clip.rotations)
    new = np.empty_like(delta)
    rotations = np.empty_like(local)
    for j in _parents_first(tuple(target.joint_parents)):
        parent = target.joint_parents[j]
        if j in overrides:
            new[:, j] = overrides[j]
            rotations[:, j] = new[:, j] if parent < 0 else np.swapaxes(new[:, parent], -1, -2) @ new[:, j]
        else:
            rotations[:, j] = local[:, j]
            new[:, j] = local[:, j] if parent < 0 else new[:, parent] @ local[:, j]
    return Clip(fps=clip.fps, joint_names=clip.joint_names, rotations=matrix_quaternions(rotations),
                root_translation=clip.root_translation, source=clip.source)


def read_fk_pose(source: Path | MotionFile, target: AnimationTarget, frames: int = 1, fps: float = 30.0) -> Clip:
    """An anny/MPFB2 FK pose file (a path or its :class:`~morph.io.motion.MotionFile`) as a clip of ``frames``
    equal frames (at ``fps``) on ``target``."""
    file = as_motion_file(source, "mpfb_pose")
    path, data = file.path, file.content
    rig_name, rotations = data.get("skeleton_type"), data.get("bone_rotations")
    if not isinstance(rig_name, str) or not isinstance(rotations, dict):
        raise InputFileError(f"{path}: an FK pose needs 'skeleton_type' (the rig) and 'bone_rotations' "
                             f"(bone -> XYZ Euler); give a file from anny/data/mpfb2/poses/<rig>_fk")
    if frames < 1:
        raise InputFileError(f"{path}: frames={frames}; an FK pose clip needs at least one frame")
    rig = _rig(rig_name)
    basis = np.tile(np.eye(3), (frames, len(rig.names), 1, 1))
    for bone, euler in rotations.items():
        if bone not in rig.names:
            raise InputFileError(f"{path}: bone_rotations.{bone} is not a bone of rig {rig_name!r}; fix the name "
                                 f"or skeleton_type")
        try:
            basis[:, rig.index(bone)] = euler_matrices(np.array(euler, dtype=np.float64)[::-1], "ZYX")
        except (TypeError, ValueError):
            raise InputFileError(f"{path}: bone_rotations.{bone} = {euler!r} is not three Euler angles") from None
    root = rig.names[0]
    translation = np.array(data.get("bone_translations", {}).get(root, [0.0, 0.0, 0.0]), dtype=np.float64)
    delta, heads = _blender_deltas(rig, basis, np.tile(translation, (frames, 1)), {})
    motion = _to_source(rig, delta, heads, fps, f"{path.name} (MPFB2 FK pose, {rig_name})", rig_name)
    return retarget(motion, target)
