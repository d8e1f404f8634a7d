"""Animated GLB: glTF animation channels that the Khronos validator accepts and that pose the mesh as morph does."""

from __future__ import annotations

import dataclasses

import numpy as np
import pygltflib
import pytest
import torch

from morph.animation.asset import asset_target, posed_vertices, rest_vertices
from morph.animation.skinning import quaternion_matrices
from morph.errors import InputFileError, TopologyMismatchError
from morph.export import error_messages, write_glb
from morph.testing.validators import assert_valid_gltf
from morph.io.gltf import accessor_array
from morph.frames import MORPH_TO_Y_UP
from morph.testing.tiny_prior import TinyPrior, tiny_textures

from .clips import expression_clip, swing_clip

COEFFS = torch.tensor([0.5, -0.3, 0.2, 0.1])


@pytest.fixture(scope="module")
def prior():
    return TinyPrior()


def _write(path, prior, clip, **kwargs):
    verts = rest_vertices(prior, COEFFS)
    joints = prior.joints(COEFFS[None])[0]
    return write_glb(path, verts, prior.topology, tiny_textures(prior.topology), joints, animation=clip, **kwargs)


def _assert_valid(path):
    report = assert_valid_gltf(path, skip=True)
    assert report["info"]["animationCount"] == 1
    return report


def _glb_pose(gltf: pygltflib.GLTF2, frame: int) -> np.ndarray:
    """Skinned positions [n, 3] (morph frame) of every primitive's vertices at ``frame``, read from the file alone:
    channel values at that key, the node hierarchy, the inverse bind matrices, JOINTS_n/WEIGHTS_n, morph targets."""
    animation = gltf.animations[0]
    local = {i: (np.array(n.translation or [0, 0, 0], float), np.array(n.rotation or [0, 0, 0, 1], float))
             for i, n in enumerate(gltf.nodes)}
    weights = None
    for channel in animation.channels:
        values = accessor_array(gltf, animation.samplers[channel.sampler].output)
        node, path = channel.target.node, channel.target.path
        if path == "weights":
            weights = values.reshape(-1, len(gltf.meshes[0].weights))[frame]
        elif path == "translation":
            local[node] = (values[frame].astype(float), local[node][1])
        else:
            local[node] = (local[node][0], values[frame].astype(float))
    parent = {c: i for i, n in enumerate(gltf.nodes) for c in (n.children or [])}

    def world(i):
        m = np.eye(4)
        m[:3, :3] = quaternion_matrices(local[i][1])
        m[:3, 3] = local[i][0]
        return world(parent[i]) @ m if i in parent else m

    skin = gltf.skins[0]
    inverse_bind = accessor_array(gltf, skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
    skinning = np.stack([world(j) for j in skin.joints]) @ inverse_bind
    out = []
    for primitive in gltf.meshes[0].primitives:
        a = primitive.attributes
        positions = accessor_array(gltf, a.POSITION).astype(float)
        if weights is not None:
            for w, target in zip(weights, primitive.targets):
                positions = positions + w * accessor_array(gltf, target["POSITION"] if isinstance(target, dict)
                                                           else target.POSITION)
        joints = np.concatenate([accessor_array(gltf, getattr(a, f"JOINTS_{s}")) for s in range(3)
                                 if getattr(a, f"JOINTS_{s}", None) is not None], axis=1)
        wts = np.concatenate([accessor_array(gltf, getattr(a, f"WEIGHTS_{s}")) for s in range(3)
                              if getattr(a, f"WEIGHTS_{s}", None) is not None], axis=1).astype(float)
        homogeneous = np.concatenate([positions, np.ones((len(positions), 1))], axis=1)
        blended = np.einsum("ni,niab->nab", wts, skinning[joints.astype(int)])
        out.append(np.einsum("nab,nb->na", blended, homogeneous)[:, :3] @ MORPH_TO_Y_UP)
    return np.concatenate(out)


def test_animated_glb_is_valid_and_every_frame_poses_as_morphs_skinning(tmp_path, prior):
    target = asset_target(prior, COEFFS)
    clip = swing_clip(target, frames=9, expressions={"jawOpen": (0.0, 1.0)})
    path = _write(tmp_path / "mesh.glb", prior, clip)
    report = _assert_valid(path)
    assert report["issues"]["numWarnings"] == 0, error_messages(report, severity=1)
    gltf = pygltflib.GLTF2.load_binary(str(path))
    times = accessor_array(gltf, gltf.animations[0].samplers[0].input)
    np.testing.assert_allclose(times, np.arange(9) / 24.0, atol=1e-6)
    rest = rest_vertices(prior, COEFFS)
    expected = posed_vertices(rest, prior.topology, clip, target)
    seam_vertex = _seam_map(gltf, rest)
    for frame in (0, 4, 8):
        got = _glb_pose(gltf, frame)
        assert np.abs(got - expected[frame][seam_vertex]).max() < 1e-5
    assert np.abs(expected[8] - rest).max() > 0.05  # the clip really moves the mesh


def _seam_map(gltf, rest):
    positions = np.concatenate([accessor_array(gltf, p.attributes.POSITION) for p in gltf.meshes[0].primitives])
    morph = positions.astype(float) @ MORPH_TO_Y_UP
    return np.linalg.norm(morph[:, None] - rest[None], axis=2).argmin(axis=1)


def test_rotations_are_turned_into_gltf_axes_and_roots_travel(tmp_path, prior):
    target = asset_target(prior, COEFFS)
    clip = swing_clip(target, frames=5, travel=0.4)
    gltf = pygltflib.GLTF2.load_binary(str(_write(tmp_path / "mesh.glb", prior, clip)))
    channels = {(c.target.node, c.target.path): accessor_array(gltf, gltf.animations[0].samplers[c.sampler].output)
                for c in gltf.animations[0].channels}
    joint_nodes = gltf.skins[0].joints
    spine = joint_nodes[list(target.joint_names).index("spine")]
    q = clip.rotations[3, list(target.joint_names).index("spine")]
    got = channels[(spine, "rotation")][3]
    # glTF (x, y, z) = morph (x, z, −y), w unchanged (or the whole quaternion negated)
    expected = np.array([q[0], q[2], -q[1], q[3]])
    assert np.allclose(got, expected, atol=1e-6) or np.allclose(got, -expected, atol=1e-6)
    root = joint_nodes[0]
    travel = channels[(root, "translation")]
    np.testing.assert_allclose(travel[-1] - travel[0], [0.0, 0.0, 0.4], atol=1e-6)  # front −y = glTF +z


def test_expression_only_clip_animates_the_weights_of_an_unskinned_mesh(tmp_path, prior):
    clip = expression_clip(["roofUp"], frames=6)
    path = write_glb(tmp_path / "mesh.glb", rest_vertices(prior, COEFFS), prior.topology, animation=clip)
    _assert_valid(path)
    gltf = pygltflib.GLTF2.load_binary(str(path))
    (channel,) = gltf.animations[0].channels
    assert channel.target.path == "weights" and gltf.nodes[channel.target.node].mesh == 0
    weights = accessor_array(gltf, gltf.animations[0].samplers[0].output).reshape(6, 2)
    assert gltf.meshes[0].extras["targetNames"] == ["jawOpen", "roofUp"]
    np.testing.assert_allclose(weights[:, 1], clip.expression_weights[:, 0], atol=1e-6)
    assert not weights[:, 0].any()  # a target the clip does not drive stays 0


def test_clips_that_do_not_fit_the_asset_are_refused(tmp_path, prior):
    target = asset_target(prior, COEFFS)
    verts = rest_vertices(prior, COEFFS)
    with pytest.raises(TopologyMismatchError, match="no skeleton"):
        write_glb(tmp_path / "a.glb", verts, prior.topology, animation=swing_clip(target))
    with pytest.raises(InputFileError, match="eyeBlinkLeft"):
        _write(tmp_path / "b.glb", prior, expression_clip(["eyeBlinkLeft"]))
    assert not list(tmp_path.iterdir())


def test_quaternion_keys_stay_in_one_hemisphere_so_clients_take_the_short_arc(tmp_path, prior):
    target = asset_target(prior, COEFFS)
    clip = swing_clip(target, frames=6)
    flipped = clip.rotations.copy()
    flipped[1::2] *= -1  # the same rotations, every other key on the far side of the sphere
    clip = dataclasses.replace(clip, rotations=flipped)
    gltf = pygltflib.GLTF2.load_binary(str(_write(tmp_path / "mesh.glb", prior, clip)))
    for channel in gltf.animations[0].channels:
        if channel.target.path == "rotation":
            keys = accessor_array(gltf, gltf.animations[0].samplers[channel.sampler].output).astype(float)
            assert (np.sum(keys[1:] * keys[:-1], axis=1) > 0).all()
