"""A Live Link Face capture drives the ictface asset: jawOpen drops the jaw, eyeBlinkLeft closes the
subject's left eye, and an ICT-named asset shows the same face at every frame."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from morph.animation import AnimationTarget
from morph.animation.livelink import LIVELINK_BLENDSHAPE_COLUMNS, read_livelink_csv
from morph.testing.livelink import FRAMES, write_capture
from morph_ictface import ICTFacePrior

pytestmark = pytest.mark.slow  # the real ICT model (converted on the session's first use)


def _target(prior) -> AnimationTarget:
    return AnimationTarget(joint_names=(), joint_parents=(), rest_heads=np.zeros((0, 3)),
                           expression_names=tuple(prior.topology.expression_names))


def _posed(prior, clip) -> np.ndarray:
    """[T, N, 3] rest + Σ_e w_te · delta_e (what a morph-target player shows), float64."""
    topology = prior.topology
    rest = prior.vertices(torch.zeros(1, prior.num_coefficients))[0].double().numpy()
    index = [topology.expression_names.index(name) for name in clip.expression_names]
    deltas = topology.expression_deltas[index].double().numpy()
    return rest[None] + np.einsum("te,enc->tnc", clip.expression_weights, deltas)


def test_a_capture_drives_jaw_open_and_eye_blink_left(default_prior, tmp_path):
    values = write_capture(tmp_path / "take.csv")
    clip = read_livelink_csv(tmp_path / "take.csv", _target(default_prior))
    assert clip.fps == 60 and clip.num_frames == FRAMES
    assert len(clip.expression_names) == 51 and "not on this asset: tongueOut" in clip.source
    weight = {name: clip.expression_weights[:, e] for e, name in enumerate(clip.expression_names)}
    assert np.allclose(weight["jawOpen"], values[:, LIVELINK_BLENDSHAPE_COLUMNS.index("JawOpen")])
    assert np.allclose(weight["eyeBlinkLeft"], values[:, LIVELINK_BLENDSHAPE_COLUMNS.index("EyeBlinkLeft")])

    posed = _posed(default_prior, clip)
    chin = int(default_prior.topology.vertex_groups["landmarks"][8])  # Multi-PIE point 8: the chin's tip
    drop = posed[0, chin, 2] - posed[:, chin, 2]
    # the chin drops as jawOpen ramps up: steadily, by centimetres at the last frame
    assert drop[-1] > 0.01 and (np.diff(drop) > 0).all()
    # eyeBlinkLeft: between frames 29 and 30 (jawOpen moves 1/89 meanwhile) the vertices that move
    # by more than 5 mm are all on the subject's left, +x
    moved = np.linalg.norm(posed[30] - posed[29], axis=1) > 0.005
    assert moved.sum() > 50 and (posed[29][moved, 0] > 0.01).all()
    moved = np.linalg.norm(posed[50] - posed[49], axis=1) > 0.005  # and it opens again
    assert moved.sum() > 50 and (posed[49][moved, 0] > 0.01).all()


def test_an_ict_named_asset_shows_the_same_face(default_prior, facekit_dir, session_cache_dir, monkeypatch, tmp_path):
    monkeypatch.setenv("MORPH_CACHE_DIR", str(session_cache_dir))
    ict = ICTFacePrior(ICTFacePrior.Config(path=str(facekit_dir), expression_names="ict"))
    write_capture(tmp_path / "take.csv")
    arkit_clip = read_livelink_csv(tmp_path / "take.csv", _target(default_prior))
    ict_clip = read_livelink_csv(tmp_path / "take.csv", _target(ict))
    assert {"jawOpen", "eyeBlink_L", "browInnerUp_L", "browInnerUp_R"} <= set(ict_clip.expression_names)
    # browInnerUp = browInnerUp_L + browInnerUp_R: the ICT halves at ARKit's weight give ARKit's shape
    assert np.abs(_posed(ict, ict_clip) - _posed(default_prior, arkit_clip)).max() < 1e-6
