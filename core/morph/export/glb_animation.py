"""glTF 2.0 animation of a :class:`~morph.animation.clip.Clip`: skin channels and morph-target weights.

Added to the GLB that :func:`~morph.export.write_glb` builds, before it is written:

* **Times.** One input accessor of the clip's frame times in seconds (``t / fps``), shared by
  every sampler (glTF lets samplers share inputs); every sampler is ``LINEAR`` (rotations are
  then slerped by the client).
* **Rotations.** One sampler and channel per joint the clip moves (a joint whose rotation stays
  the identity in every frame needs no channel: it stays at its rest, which is its bind pose).
  A rotation R in morph's world becomes ``M R Mᵀ`` in glTF's, M the axis change of
  :data:`~morph.frames.MORPH_TO_Y_UP` (a proper rotation), so a quaternion's vector part
  turns like a point: glTF (x, y, z) = morph (x, z, −y), w unchanged. Quaternions are written
  unit length in float32, hemisphere-continuous (q and −q are one rotation; flipping to the
  side nearer the previous frame keeps a client's slerp on the short arc).
* **Root translation.** A ``translation`` channel on each root joint: its rest offset (the node's
  translation) plus the clip's root translation, turned into glTF axes.
* **Expression weights.** One ``weights`` channel on the mesh node, ``T × M`` values for the M
  morph targets in ``mesh.extras.targetNames`` order; targets the clip does not drive stay 0. A
  mesh made of parts (one node per part, every part with the same targets) gets one channel per
  part's node, all reading one output accessor.

pygltflib builds the JSON; the accessors go into the same binary chunk as the mesh.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import pygltflib as gl

from ..errors import InputFileError
from ..frames import morph_to_gltf

__all__ = ["add_animation", "driven_joints", "gltf_quaternions", "hemisphere_continuous"]

_FLOAT = 5126


def gltf_quaternions(quaternions: np.ndarray) -> np.ndarray:
    """[..., 4] morph-frame unit quaternions (x, y, z, w) -> the same rotations in glTF's frame."""
    q = np.asarray(quaternions, dtype=np.float64)
    return np.concatenate([morph_to_gltf(q[..., :3]), q[..., 3:]], axis=-1)


def hemisphere_continuous(quaternions: np.ndarray) -> np.ndarray:
    """[T, ..., 4] unit quaternions, each frame's flipped into the hemisphere of the previous frame's.

    q and −q are one rotation, but a client interpolating between keys takes the short arc only
    when neighbouring keys lie in one hemisphere.
    """
    q = np.array(quaternions, dtype=np.float64)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    for t in range(1, len(q)):
        flip = np.sum(q[t] * q[t - 1], axis=-1) < 0
        q[t][flip] = -q[t][flip]
    return q


def driven_joints(rotations: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
    """[J] bool: joints whose rotation [T, J, 4] leaves the identity in some frame."""
    q = np.asarray(rotations, dtype=np.float64)
    if q.size == 0:
        return np.zeros(q.shape[1] if q.ndim == 3 else 0, dtype=bool)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return (1.0 - np.abs(q[..., 3]) > tolerance).any(axis=0)


def _weights_table(clip: Any, target_names: Sequence[str]) -> np.ndarray | None:
    """[T, M] weights of every morph target (0 where the clip does not drive it), or None."""
    if not len(clip.expression_names):
        return None
    index = {name: m for m, name in enumerate(target_names)}
    unknown = [name for name in clip.expression_names if name not in index]
    if unknown:
        raise InputFileError(f"the clip drives expression targets {unknown[:5]} that the asset does not have; "
                             f"its targets are {list(target_names)[:8]}{'…' if len(target_names) > 8 else ''}")
    weights = np.asarray(clip.expression_weights, dtype=np.float64)
    table = np.zeros((weights.shape[0], len(target_names)))
    table[:, [index[name] for name in clip.expression_names]] = weights
    return table


def add_animation(gltf: gl.GLTF2, buffer: Any, clip: Any, joint_nodes: Sequence[int], joint_parents: Sequence[int],
                  mesh_node: int | Sequence[int], target_names: Sequence[str], name: str = "animation") -> int:
    """Append ``clip`` as ``gltf.animations[…]``; returns its index.

    Args:
        gltf, buffer: the document and its binary chunk (``morph.export.glb._Buffer``).
        clip: the :class:`~morph.animation.clip.Clip` (already on this asset's joints and targets).
        joint_nodes: J node indices of the skin's joints (clip order); empty for an unrigged mesh.
        joint_parents: J parent indices (−1 for a root).
        mesh_node: the node holding the mesh (the ``weights`` channel's target), or the nodes of a
            mesh made of parts (one ``weights`` channel each, sharing one output accessor).
        target_names: the mesh's morph targets, ``mesh.extras.targetNames`` order.
    """
    count = clip.num_frames
    if count < 1:
        raise InputFileError(f"clip {clip.source or ''} has no frames; nothing to animate".replace("  ", " "))
    animation = gl.Animation(name=name, samplers=[], channels=[])
    times = buffer.accessor(clip.times.astype(np.float32), "SCALAR", _FLOAT, target=None, bounds=True)

    def channel(node: int, path: str, values: np.ndarray, kind: str) -> None:
        output = buffer.accessor(values, kind, _FLOAT, target=None)
        animation.samplers.append(gl.AnimationSampler(input=times, output=output, interpolation="LINEAR"))
        animation.channels.append(gl.AnimationChannel(sampler=len(animation.samplers) - 1,
                                                      target=gl.AnimationChannelTarget(node=node, path=path)))

    if len(clip.joint_names):
        if len(clip.joint_names) != len(joint_nodes):
            raise InputFileError(f"the clip animates {len(clip.joint_names)} joints, the asset has "
                                 f"{len(joint_nodes)}; a clip must be retargeted onto this asset")
        rotations = gltf_quaternions(np.asarray(clip.rotations, dtype=np.float64))
        for j in np.nonzero(driven_joints(clip.rotations))[0]:
            channel(joint_nodes[j], "rotation", hemisphere_continuous(rotations[:, j]), "VEC4")
        offsets = morph_to_gltf(np.asarray(clip.root_translation, dtype=np.float64))
        for j, parent in enumerate(joint_parents):
            if parent == -1:
                rest = np.asarray(gltf.nodes[joint_nodes[j]].translation or [0.0, 0.0, 0.0], dtype=np.float64)
                channel(joint_nodes[j], "translation", rest[None] + offsets, "VEC3")
    weights = _weights_table(clip, target_names)
    if weights is not None:
        if weights.shape[0] != count:
            raise InputFileError(f"the clip has {count} skeletal frames but {weights.shape[0]} frames of "
                                 f"expression weights; both parts must share the frames")
        nodes = [mesh_node] if isinstance(mesh_node, (int, np.integer)) else list(mesh_node)
        output = buffer.accessor(weights.reshape(-1), "SCALAR", _FLOAT, target=None)
        for node in nodes:  # a mesh made of parts: the same weights drive every part's node
            animation.samplers.append(gl.AnimationSampler(input=times, output=output, interpolation="LINEAR"))
            animation.channels.append(gl.AnimationChannel(sampler=len(animation.samplers) - 1,
                                                          target=gl.AnimationChannelTarget(node=node, path="weights")))
    if not animation.channels:
        raise InputFileError("the clip moves no joint and drives no expression of this asset; nothing to animate")
    gltf.animations.append(animation)
    return len(gltf.animations) - 1
