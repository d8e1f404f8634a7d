"""glTF animations: a morph GLB's own animation round-trips (LINEAR, STEP, CUBICSPLINE samplers,
morph-target weights by name); malformed files name the file and the fix."""

from __future__ import annotations

import numpy as np
import pygltflib as gl
import pytest
import torch

from morph.animation import Clip, animation_target
from morph.animation.gltf_motion import read_gltf_motion
from morph.animation.rotations import matrix_quaternions, quaternion_matrices
from morph.animation.skinning import joint_world_transforms
from morph.errors import InputFileError
from morph.export import write_glb
from morph.frames import MORPH_TO_Y_UP
from morph.testing.tiny_prior import TinyPrior

FPS = 10.0


def _clip(target, frames: int = 6) -> Clip:
    rng = np.random.default_rng(3)
    count = len(target.joint_names)
    axes = rng.normal(size=(count, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = 0.6 * np.sin(np.arange(frames)[:, None] / 2.0 + rng.uniform(0, 6, count))
    quats = np.concatenate([np.sin(angles / 2)[..., None] * axes, np.cos(angles / 2)[..., None]], -1)
    root = np.stack([np.zeros(frames), -0.1 * np.arange(frames), 0.01 * np.sin(np.arange(frames))], -1)
    weights = np.stack([np.linspace(0, 1, frames), np.linspace(1, 0, frames) ** 2], -1)
    return Clip(fps=FPS, joint_names=target.joint_names, rotations=quats, root_translation=root,
                expression_names=target.expression_names, expression_weights=weights)


def _append(gltf: gl.GLTF2, blob: bytearray, array: np.ndarray, kind: str) -> int:
    data = np.ascontiguousarray(array, dtype=np.float32)
    blob.extend(b"\x00" * ((-len(blob)) % 4))
    gltf.bufferViews.append(gl.BufferView(buffer=0, byteOffset=len(blob), byteLength=data.nbytes))
    blob.extend(data.tobytes())
    extra = {"min": [float(data.min())], "max": [float(data.max())]} if kind == "SCALAR" else {}
    gltf.accessors.append(gl.Accessor(bufferView=len(gltf.bufferViews) - 1, componentType=5126,
                                      count=len(data), type=kind, **extra))
    return len(gltf.accessors) - 1


def _animated_glb(path, prior, target, clip, interpolation: str):
    """morph's GLB of the tiny prior plus ``clip`` as a glTF animation (glTF frame, y-up)."""
    write_glb(path, prior.vertices(torch.zeros(1, prior.num_coefficients))[0], prior.topology,
              joints_world=target.rest_heads)
    gltf = gl.GLTF2().load(str(path))
    blob = bytearray(gltf.binary_blob())
    axes = MORPH_TO_Y_UP
    nodes = {node.name: i for i, node in enumerate(gltf.nodes)}
    times = np.arange(clip.num_frames) / clip.fps
    animation = gl.Animation(name="walk", samplers=[], channels=[])

    def channel(node, kind, values, width):
        if interpolation == "CUBICSPLINE":  # zero tangents: the curve passes through the keys
            zeros = np.zeros_like(values)
            values = np.stack([zeros, values, zeros], axis=1).reshape(-1, values.shape[-1])
        if kind == "weights":  # one SCALAR per target and key
            values, width = values.reshape(-1, 1), 1
        output = _append(gltf, blob, values, {3: "VEC3", 4: "VEC4", 1: "SCALAR"}[width])
        animation.samplers.append(gl.AnimationSampler(input=_append(gltf, blob, times, "SCALAR"), output=output,
                                                      interpolation=interpolation))
        animation.channels.append(gl.AnimationChannel(sampler=len(animation.samplers) - 1,
                                                      target=gl.AnimationChannelTarget(node=node, path=kind)))

    rotations = quaternion_matrices(clip.rotations)
    for j, name in enumerate(target.joint_names):
        channel(nodes[name], "rotation", matrix_quaternions(axes @ rotations[:, j] @ axes.T), 4)
    root = target.joint_names[0]
    channel(nodes[root], "translation", (target.rest_heads[0] + clip.root_translation) @ axes.T, 3)
    mesh_node = next(i for i, node in enumerate(gltf.nodes) if node.mesh is not None)
    channel(mesh_node, "weights", clip.expression_weights, clip.expression_weights.shape[1])
    gltf.animations.append(animation)
    gltf.buffers[0].byteLength = len(blob)
    gltf.set_binary_blob(bytes(blob))
    gltf.save(str(path))
    return path


@pytest.mark.parametrize("interpolation", ["LINEAR", "STEP", "CUBICSPLINE"])
def test_a_morph_glb_animation_round_trips(tmp_path, interpolation):
    prior = TinyPrior()
    target = animation_target(prior, 0.5 * prior.bounds[1])
    clip = _clip(target)
    path = _animated_glb(tmp_path / "anim.glb", prior, target, clip, interpolation)
    back = read_gltf_motion(path, target, fps=FPS)
    assert back.joint_names == target.joint_names and back.num_frames == clip.num_frames
    np.testing.assert_allclose(quaternion_matrices(back.rotations), quaternion_matrices(clip.rotations), atol=2e-6)
    np.testing.assert_allclose(back.root_translation, clip.root_translation, atol=2e-6)
    assert back.expression_names == ("jawOpen", "roofUp")
    np.testing.assert_allclose(back.expression_weights, clip.expression_weights, atol=1e-6)


def test_resampling_between_keys(tmp_path):
    prior = TinyPrior()
    target = animation_target(prior, torch.zeros(prior.num_coefficients))
    clip = _clip(target)
    path = _animated_glb(tmp_path / "anim.glb", prior, target, clip, "LINEAR")
    double = read_gltf_motion(path, target, fps=2 * FPS)
    assert double.num_frames == 2 * clip.num_frames - 1
    np.testing.assert_allclose(double.root_translation[1], clip.root_translation[:2].mean(0), atol=1e-6)
    step = read_gltf_motion(_animated_glb(tmp_path / "step.glb", prior, target, clip, "STEP"), target, fps=2 * FPS)
    np.testing.assert_allclose(step.root_translation[1], clip.root_translation[0], atol=1e-6)


def test_errors_name_the_file(tmp_path):
    prior = TinyPrior()
    target = animation_target(prior, torch.zeros(prior.num_coefficients))
    still = write_glb(tmp_path / "still.glb", prior.vertices(torch.zeros(1, 4))[0], prior.topology,
                      joints_world=target.rest_heads)
    with pytest.raises(InputFileError, match=r"still\.glb: has no animations; export the file with its animation"):
        read_gltf_motion(still, target)
    (tmp_path / "junk.glb").write_bytes(b"not a glTF file at all")
    with pytest.raises(InputFileError, match=r"junk\.glb: not a readable glTF file"):
        read_gltf_motion(tmp_path / "junk.glb", target)
    path = _animated_glb(tmp_path / "anim.glb", prior, target, _clip(target), "LINEAR")
    with pytest.raises(InputFileError, match=r"anim\.glb: no animation named 'run'; it has 'walk'"):
        read_gltf_motion(path, target, animation="run")


def test_joints_with_rest_rotations_read_as_the_same_motion(tmp_path):
    """A glTF from another tool has rotated joint frames at rest (Blender's bone axes): the same
    world motion must come out, whatever each node's rest rotation."""
    prior = TinyPrior()
    target = animation_target(prior, torch.zeros(prior.num_coefficients))
    clip = _clip(target)
    path = _animated_glb(tmp_path / "anim.glb", prior, target, clip, "LINEAR")
    gltf = gl.GLTF2().load(str(path))
    axes = MORPH_TO_Y_UP
    nodes = {node.name: i for i, node in enumerate(gltf.nodes)}
    rng = np.random.default_rng(5)
    rest_local = quaternion_matrices(rng.normal(size=(len(target.joint_names), 4)))
    heads = target.rest_heads @ axes.T                                               # glTF frame
    world_rest, delta = {}, axes @ joint_world_transforms(clip, target)[..., :3, :3] @ axes.T
    for j, name in enumerate(target.joint_names):  # parents come first in the tiny rig
        parent = target.joint_parents[j]
        parent_rest = world_rest[parent] if parent >= 0 else np.eye(3)
        world_rest[j] = parent_rest @ rest_local[j]
        node = gltf.nodes[nodes[name]]
        node.rotation = matrix_quaternions(rest_local[j]).tolist()
        node.translation = (parent_rest.T @ (heads[j] - (heads[parent] if parent >= 0 else 0.0))).tolist()
    blob = bytearray(gltf.binary_blob())
    rotation_channels = [c for c in gltf.animations[0].channels if c.target.path == "rotation"]
    for channel in rotation_channels:
        j = target.joint_names.index(gltf.nodes[channel.target.node].name)
        parent = target.joint_parents[j]
        posed = delta[:, j] @ world_rest[j]                                         # P_j = D_j O_j
        parent_posed = delta[:, parent] @ world_rest[parent] if parent >= 0 else np.eye(3)
        values = matrix_quaternions(np.swapaxes(parent_posed, -1, -2) @ posed).astype(np.float32)
        view = gltf.bufferViews[gltf.accessors[gltf.animations[0].samplers[channel.sampler].output].bufferView]
        blob[view.byteOffset:view.byteOffset + view.byteLength] = values.tobytes()
    root = next(c for c in gltf.animations[0].channels if c.target.path == "translation")
    view = gltf.bufferViews[gltf.accessors[gltf.animations[0].samplers[root.sampler].output].bufferView]
    blob[view.byteOffset:view.byteOffset + view.byteLength] = \
        ((heads[0] + clip.root_translation @ axes.T)).astype(np.float32).tobytes()
    gltf.set_binary_blob(bytes(blob))
    gltf.save(str(path))
    back = read_gltf_motion(path, target, fps=FPS)
    np.testing.assert_allclose(joint_world_transforms(back, target), joint_world_transforms(clip, target), atol=1e-5)
