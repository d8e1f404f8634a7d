"""Animated USD: a UsdSkelAnimation that UsdValidation accepts and that UsdSkel poses exactly as morph's skinning."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from morph.animation.asset import asset_target, posed_vertices, rest_vertices
from morph.errors import TopologyMismatchError
from morph.export import validate_usd, write_glb, write_usd
from morph.testing.validators import assert_valid_gltf
from morph.export.usd_check import usd_posed_points
from morph.testing.tiny_prior import TinyPrior

from .clips import expression_clip, swing_clip
from .conftest import RIGS

COEFFS = torch.tensor([0.5, -0.3, 0.2, 0.1])


@pytest.fixture(scope="module")
def prior():
    return TinyPrior()


def _stage(path):
    from pxr import Usd

    return Usd.Stage.Open(str(path))


def test_usdskel_poses_every_frame_as_morph_with_expressions(tmp_path, prior):
    target = asset_target(prior, COEFFS)
    clip = swing_clip(target, frames=9, expressions={"jawOpen": (0.0, 1.0), "roofUp": (1.0, 0.2)})
    rest = rest_vertices(prior, COEFFS)
    path = write_usd(tmp_path / "mesh.usdc", rest, prior.topology, None, prior.joints(COEFFS[None])[0],
                     animation=clip)
    assert validate_usd(path, severity="warning") == []
    expected = posed_vertices(rest, prior.topology, clip, target)
    errors = [np.abs(usd_posed_points(path, frame) - expected[frame]).max() for frame in range(9)]
    assert max(errors) < 1e-6, errors
    assert np.abs(expected[4] - rest).max() > 0.05
    stage = _stage(path)
    assert (stage.GetTimeCodesPerSecond(), stage.GetFramesPerSecond()) == (24.0, 24.0)
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 8.0)


def test_animation_is_bound_and_names_the_skeletons_joints_and_every_blend_shape(tmp_path, prior):
    from pxr import UsdSkel

    target = asset_target(prior, COEFFS)
    clip = swing_clip(target, frames=4, expressions={"roofUp": (0.0, 1.0)})
    path = write_usd(tmp_path / "mesh.usda", rest_vertices(prior, COEFFS), prior.topology, None,
                     prior.joints(COEFFS[None])[0], animation=clip)
    stage = _stage(path)
    skeleton = UsdSkel.Skeleton(stage.GetPrimAtPath("/morph/Skeleton"))
    (source,) = UsdSkel.BindingAPI(skeleton.GetPrim()).GetAnimationSourceRel().GetTargets()
    animation = UsdSkel.Animation(stage.GetPrimAtPath(source))
    assert list(animation.GetJointsAttr().Get()) == list(skeleton.GetJointsAttr().Get())
    assert list(animation.GetBlendShapesAttr().Get()) == ["jawOpen", "roofUp"]
    weights = np.array([animation.GetBlendShapeWeightsAttr().Get(t) for t in range(4)])
    np.testing.assert_allclose(weights, np.stack([np.zeros(4), np.linspace(0, 1, 4)], axis=1), atol=1e-7)
    rotation = animation.GetRotationsAttr().Get(2)[3]  # joint 3 (chest): (w, x, y, z) in USD
    q = clip.rotations[2, 3]
    assert np.allclose([rotation.GetReal(), *rotation.GetImaginary()], [q[3], q[0], q[1], q[2]], atol=1e-6)
    travel = np.array(animation.GetTranslationsAttr().Get(3)[0]) - np.array(animation.GetTranslationsAttr().Get(0)[0])
    np.testing.assert_allclose(travel, clip.root_translation[3] - clip.root_translation[0], atol=1e-6)


def test_expression_only_clip_on_an_unrigged_mesh(tmp_path, prior):
    clip = expression_clip(["jawOpen", "roofUp"], frames=5)
    rest = rest_vertices(prior, COEFFS)
    path = write_usd(tmp_path / "mesh.usdc", rest, prior.topology, None, None, animation=clip)
    assert validate_usd(path) == []
    expected = posed_vertices(rest, prior.topology, clip, asset_target(prior, COEFFS))
    for frame in range(5):
        assert np.abs(usd_posed_points(path, frame) - expected[frame]).max() < 1e-6
    assert np.abs(expected[2] - rest).max() > 0.01
    with pytest.raises(TopologyMismatchError, match="no skeleton"):
        write_usd(tmp_path / "b.usdc", rest, prior.topology, None, None,
                  animation=swing_clip(asset_target(prior, COEFFS)))


@pytest.mark.slow
@pytest.mark.parametrize("rig", RIGS)
def test_body_outputs_are_valid_and_usdskel_matches_morph_within_0_1_mm(rig, tmp_path, body_priors):
    prior, _ = body_priors(rig)
    coefficients = 0.5 * prior.bounds[1].detach().float()
    target = asset_target(prior, coefficients)
    clip = swing_clip(target, frames=5, expressions={"jawOpen": (0.0, 1.0), "eyeBlinkLeft": (1.0, 0.0)})
    rest = rest_vertices(prior, coefficients)
    path = write_usd(tmp_path / "mesh.usdc", rest, prior.topology, None, target.rest_heads, animation=clip)
    assert validate_usd(path) == []
    expected = posed_vertices(rest, prior.topology, clip, target)
    error = max(np.abs(usd_posed_points(path, frame) - expected[frame]).max() for frame in (0, 2, 4))
    print(f"UsdSkel vs morph skinning, body ({rig} rig), max vertex error {error * 1000:.4f} mm")
    assert error < 1e-4
    assert np.abs(expected[2] - rest).max() > 0.05
    glb = write_glb(tmp_path / "mesh.glb", rest, prior.topology, None, target.rest_heads, animation=clip)
    report = assert_valid_gltf(glb, skip=True)
    assert report["info"]["animationCount"] == 1
