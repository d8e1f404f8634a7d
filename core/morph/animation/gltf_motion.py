"""The animation of a glTF 2.0 file (``.glb``/``.gltf``) as a morph clip (pygltflib).

The file is read and its buffers checked by :func:`morph.io.motion.read_motion_file` (through
:func:`morph.io.gltf.parse_gltf`); this module samples and retargets its animation.

* Which animation: the first, or the one named by ``animation``.
* Skeleton: the joints of the file's first skin (else every node the animation moves, with
  their ancestors among them). A node's rest is its own TRS (or matrix) in the file; its
  animated rotation replaces the rest rotation, so the motion relative to rest is
  ``L_rest⁻¹ · L(t)`` in the node's rest frame (:class:`~morph.animation.retarget.SourceMotion`).
  The skeleton root's animated translation (with every ancestor's transform) moves the hips;
  other joints' translations and all scales are not retargeted (bone lengths are the target's).
* Samplers: ``LINEAR`` (slerp for rotations), ``STEP`` and ``CUBICSPLINE`` (Hermite with the
  stored tangents, the spec's formula, rotations normalised) sampled at ``fps`` from the first
  to the last key of the animation; before and after a channel's keys its first and last values
  hold. glTF stores no frame rate: by default ``fps`` is the rate of the keys where they are
  evenly spaced (a GLB morph wrote, most exports: :func:`key_rate`), else 30.
* Axes: glTF is y-up, front +z; morph is z-up, front −y (:func:`morph.frames.gltf_to_morph`).
* Names: exact joint names where they match the target rig, else through the humanoid map.
* Morph targets: ``weights`` channels of a mesh node drive the target's expressions whose
  names match ``mesh.extras.targetNames`` (the convention Blender and three.js read).

A GLB that morph wrote (joint nodes with translations only, identity rest rotations) reads
back into the clip it was written from (tested with LINEAR, STEP and CUBICSPLINE samplers).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputFileError
from ..frames import MORPH_TO_Y_UP
from ..io.motion import MotionFile, as_motion_file
from .clip import AnimationTarget, Clip
from .retarget import SourceMotion, retarget
from .rotations import matrix_quaternions, quaternion_matrices, slerp

__all__ = ["read_gltf_motion", "read_gltf_source", "key_rate", "DEFAULT_FPS"]

#: the sampling rate of an animation whose keys are not evenly spaced (glTF stores no frame rate)
DEFAULT_FPS = 30.0
#: key spacings this close (seconds) are one spacing: key times are float32 in the file
_SPACING_TOLERANCE = 1e-4
#: glTF (y-up, front +z) -> morph (z-up, front −y) for column vectors: morph = G · gltf
_GLTF_TO_MORPH = MORPH_TO_Y_UP.T
_NORMALIZED = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}


def _accessor(path: Path, gltf, index: int, what: str) -> np.ndarray:
    from ..io.gltf import accessor_array

    try:
        data = accessor_array(gltf, index).astype(np.float64)
    except Exception as error:
        raise InputFileError(f"{path}: {what} (accessor {index}) is unreadable ({error}); export the "
                             f"file again without sparse or interleaved animation data") from None
    accessor = gltf.accessors[index]
    if accessor.normalized and accessor.componentType in _NORMALIZED:
        data = np.maximum(data / _NORMALIZED[accessor.componentType], -1.0)
    return data.reshape(accessor.count, -1)


def _sample(times: np.ndarray, values: np.ndarray, interpolation: str, at: np.ndarray, rotation: bool) -> np.ndarray:
    """Values [len(at), W] of one sampler (keys ``times`` [K], ``values`` [K, W] or [3K, W])."""
    if interpolation == "CUBICSPLINE":
        tangents_in, points, tangents_out = values[0::3], values[1::3], values[2::3]
    else:
        points = values
    at = np.clip(at, times[0], times[-1])
    # key times are float32 in the file: a frame within a microsecond of a key is on it
    k = np.clip(np.searchsorted(times, at + 1e-6, side="right") - 1, 0, len(times) - 1)
    k1 = np.minimum(k + 1, len(times) - 1)
    span = np.where(k1 > k, times[k1] - times[k], 1.0)
    t = np.clip(np.where(k1 > k, (at - times[k]) / span, 0.0), 0.0, 1.0)[:, None]
    if interpolation == "STEP":
        out = points[k]
    elif interpolation == "CUBICSPLINE":
        t2, t3 = t * t, t * t * t
        out = ((2 * t3 - 3 * t2 + 1) * points[k] + (t3 - 2 * t2 + t) * span[:, None] * tangents_out[k]
               + (-2 * t3 + 3 * t2) * points[k1] + (t3 - t2) * span[:, None] * tangents_in[k1])
    elif rotation:
        out = slerp(points[k], points[k1], t[:, 0])
    else:
        out = points[k] + t * (points[k1] - points[k])
    if rotation:
        out = out / np.linalg.norm(out, axis=1, keepdims=True)
    return out


def _node_rest(node) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(translation [3], rotation (x, y, z, w), scale [3]) of a node at rest (its matrix decomposed)."""
    if node.matrix is not None and list(node.matrix) != list(np.eye(4).T.ravel()):
        matrix = np.array(node.matrix, dtype=np.float64).reshape(4, 4).T  # column-major in the file
        scale = np.linalg.norm(matrix[:3, :3], axis=0)
        return matrix[:3, 3], matrix_quaternions(matrix[:3, :3] / scale), scale
    return (np.array(node.translation or [0.0, 0.0, 0.0], dtype=np.float64),
            np.array(node.rotation or [0.0, 0.0, 0.0, 1.0], dtype=np.float64),
            np.array(node.scale or [1.0, 1.0, 1.0], dtype=np.float64))


def _trs(translation: np.ndarray, rotation: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """[T, 4, 4] from [T, 3], [T, 4], [T, 3]."""
    out = np.tile(np.eye(4), (len(translation), 1, 1))
    out[:, :3, :3] = quaternion_matrices(rotation) * scale[:, None, :]
    out[:, :3, 3] = translation
    return out


def key_rate(key_times: list[np.ndarray]) -> float:
    """The frame rate of evenly spaced keys (every channel's ``key_times`` [K] on one grid), else ``DEFAULT_FPS``.

    A rate within 0.001 of a whole number is that number (1/24 s in float32 is not exactly 1/24).
    """
    times = np.unique(np.concatenate([np.asarray(t, dtype=np.float64) for t in key_times]))
    spacings = np.diff(times)
    if len(spacings) == 0 or spacings.min() <= 0:
        return DEFAULT_FPS
    step = float(np.median(spacings))
    # every key on the grid of the median spacing (a channel may skip frames, never fall between them)
    offsets = (times - times[0]) / step
    if np.abs(offsets - np.round(offsets)).max() * step > _SPACING_TOLERANCE:
        return DEFAULT_FPS
    rate = 1.0 / step
    return float(round(rate)) if abs(rate - round(rate)) < 1e-3 else rate


def read_gltf_source(source: Path | MotionFile, animation: str | None = None, fps: float | None = None
                     ) -> tuple[SourceMotion | None, dict[str, np.ndarray], int, float]:
    """(skeletal motion or None, morph-target name -> [T] weights, frame count, fps) of a glTF file (a path,
    or the :class:`~morph.io.motion.MotionFile` read from it).

    ``fps``: the sampling rate; default the rate of the file's keys (:func:`key_rate`).
    """
    motion = as_motion_file(source, "gltf")
    path, gltf = motion.path, motion.content
    if not gltf.animations:
        raise InputFileError(f"{path}: has no animations; export the file with its animation (an action/clip)")
    names = [a.name or f"animation {i}" for i, a in enumerate(gltf.animations)]
    if animation is None:
        chosen = gltf.animations[0]
    elif animation in names:
        chosen = gltf.animations[names.index(animation)]
    else:
        raise InputFileError(f"{path}: no animation named {animation!r}; it has {', '.join(map(repr, names))}")
    channels = []
    for c, channel in enumerate(chosen.channels):
        sampler = chosen.samplers[channel.sampler]
        if channel.target.node is None:
            continue
        interpolation = sampler.interpolation or "LINEAR"
        if interpolation not in ("LINEAR", "STEP", "CUBICSPLINE"):
            raise InputFileError(f"{path}: animations[{names.index(chosen.name or names[0])}].samplers"
                                 f"[{channel.sampler}].interpolation {interpolation!r} is not a glTF interpolation; "
                                 f"use LINEAR, STEP or CUBICSPLINE")
        times = _accessor(path, gltf, sampler.input, f"channel {c}'s input")[:, 0]
        values = _accessor(path, gltf, sampler.output, f"channel {c}'s output")
        expected = len(times) * (3 if interpolation == "CUBICSPLINE" else 1)
        if channel.target.path == "weights":
            values = values.reshape(expected, -1)
        if len(values) != expected or len(times) == 0 or np.any(np.diff(times) < 0):
            raise InputFileError(f"{path}: channel {c} ({channel.target.path} of node {channel.target.node}) has "
                                 f"{len(times)} key times and {len(values)} values (expected {expected}, times "
                                 f"increasing); export the animation again")
        channels.append((channel.target.node, channel.target.path, times, values, interpolation))
    if not channels:
        raise InputFileError(f"{path}: animation {names[gltf.animations.index(chosen)]!r} animates no node")
    start = min(ch[2][0] for ch in channels)
    end = max(ch[2][-1] for ch in channels)
    if fps is None:
        fps = key_rate([ch[2] for ch in channels])
    frames = int(np.floor((end - start) * fps + 1e-6)) + 1
    at = start + np.arange(frames) / fps

    weights: dict[str, np.ndarray] = {}
    for node, kind, times, values, interpolation in channels:
        if kind != "weights":
            continue
        mesh = gltf.meshes[gltf.nodes[node].mesh] if gltf.nodes[node].mesh is not None else None
        target_names = list((mesh.extras or {}).get("targetNames", [])) if mesh is not None else []
        sampled = _sample(times, values, interpolation, at, rotation=False)
        for e, name in enumerate(target_names[:sampled.shape[1]]):
            weights[name] = sampled[:, e]
    return _skeleton_motion(path, gltf, channels, at, fps), weights, frames, fps


def _skeleton_motion(path: Path, gltf, channels, at: np.ndarray, fps: float) -> SourceMotion | None:
    animated = {node for node, kind, *_ in channels if kind in ("translation", "rotation", "scale")}
    if not animated:
        return None
    parent_of = {child: n for n, node in enumerate(gltf.nodes) for child in (node.children or [])}
    if gltf.skins:
        joints = list(gltf.skins[0].joints)
    else:
        joints = sorted(animated)
    joint_set = set(joints)
    frames = len(at)
    # every node's local TRS at every frame (rest where not animated)
    local = {}
    for n, node in enumerate(gltf.nodes):
        translation, rotation, scale = _node_rest(node)
        local[n] = [np.tile(translation, (frames, 1)), np.tile(rotation, (frames, 1)), np.tile(scale, (frames, 1))]
    rest_local = {n: _trs(*(value[:1] for value in local[n]))[0] for n in local}
    for node, kind, times, values, interpolation in channels:
        if kind in ("translation", "rotation", "scale"):
            slot = ("translation", "rotation", "scale").index(kind)
            local[node][slot] = _sample(times, values, interpolation, at, rotation=(kind == "rotation"))

    def chain(n: int, posed: bool) -> np.ndarray:
        matrix = _trs(*local[n]) if posed else rest_local[n][None]
        return matrix if n not in parent_of else chain(parent_of[n], posed) @ matrix

    to_morph = np.eye(4)
    to_morph[:3, :3] = _GLTF_TO_MORPH
    rest_world = np.array([(to_morph @ chain(j, False))[0] for j in joints])           # [S, 4, 4]
    posed_world = np.stack([to_morph @ chain(j, True) for j in joints], axis=1)       # [T, S, 4, 4]
    rest_frames = rest_world[:, :3, :3] / np.linalg.norm(rest_world[:, :3, :3], axis=1, keepdims=True)
    posed_frames = posed_world[..., :3, :3] / np.linalg.norm(posed_world[..., :3, :3], axis=2, keepdims=True)
    parents = tuple(joints.index(parent_of[j]) if parent_of.get(j) in joint_set else -1 for j in joints)
    rotations = np.empty((frames, len(joints), 3, 3))
    for s in range(len(joints)):  # rotation relative to rest, in the joint's rest frame
        parent_posed = posed_frames[:, parents[s]] if parents[s] >= 0 else np.eye(3)
        parent_rest = rest_frames[parents[s]] if parents[s] >= 0 else np.eye(3)
        relative = np.swapaxes(parent_posed, -1, -2) @ posed_frames[:, s]                  # L(t)
        rest_relative = parent_rest.T @ rest_frames[s]                                  # L_rest
        rotations[:, s] = rest_relative.T @ relative if parents[s] >= 0 else rest_frames[s].T @ posed_frames[:, s]
    names = tuple(gltf.nodes[j].name or f"node{j}" for j in joints)
    roots = [s for s, p in enumerate(parents) if p < 0]
    return SourceMotion(joint_names=names, joint_parents=parents, rest_heads=rest_world[:, :3, 3],
                        rest_orientations=rest_frames, rotations=matrix_quaternions(rotations),
                        root_translation=posed_world[:, roots[0], :3, 3] - rest_world[roots[0], :3, 3], fps=fps,
                        source=f"{path.name} (glTF)")


def read_gltf_motion(source: Path | MotionFile, target: AnimationTarget, animation: str | None = None,
                     fps: float | None = None) -> Clip:
    """The (first, or named) animation of a glTF/GLB file (a path or its :class:`~morph.io.motion.MotionFile`)
    retargeted onto ``target`` (``fps``: see :func:`read_gltf_source`)."""
    file = as_motion_file(source, "gltf")
    path = file.path
    motion, weights, frames, fps = read_gltf_source(file, animation, fps)
    expressions = tuple(name for name in target.expression_names if name in weights)
    if motion is None and not expressions:
        raise InputFileError(f"{path}: its animation moves no joint and no morph target named like the asset's "
                             f"expressions ({', '.join(target.expression_names[:3]) or 'none'}…); name the morph "
                             f"targets in mesh.extras.targetNames")
    expression_weights = np.stack([weights[name] for name in expressions], axis=1) if expressions \
        else np.zeros((frames, 0))
    if motion is None:
        return Clip(fps=fps, expression_names=expressions, expression_weights=expression_weights,
                    source=f"{path.name} (glTF)")
    try:
        clip = retarget(motion, target)
    except ValueError as error:
        raise InputFileError(f"{path}: {error}; name the joints like the rig or a known naming "
                             f"(Mixamo, Unreal, CMU, MakeHuman)") from None
    return Clip(fps=clip.fps, joint_names=clip.joint_names, rotations=clip.rotations,
                root_translation=clip.root_translation, expression_names=expressions,
                expression_weights=expression_weights, source=clip.source)
