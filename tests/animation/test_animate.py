"""``morph animate RUN MOTION -o OUT`` end to end on tiny runs: the folder, its files, and the refusals."""

from __future__ import annotations

import dataclasses
import itertools
import json

import numpy as np
import pytest
from PIL import Image

from morph.animation.animate import ANIMATION_MARKER, is_animation_folder, load_clip
from morph.animation.asset import asset_target, posed_vertices, rest_vertices
from morph.animation.preview import LABEL_HEIGHT
from morph.export import write_glb
from morph.testing.validators import assert_valid_gltf
from morph.io.gltf import read_glb
from morph.export.usd_check import usd_posed_points, validate_usd
from morph.prior import LinearPrior
from morph.registry import register_plugin, unregister_plugin
from morph.run.folder import load_run
from morph.testing.tiny_prior import TinyPrior, make_tiny_linear_model, write_tiny_run
from tests.cli.helpers import folder_hash, morph, one_line

from .clips import swing_clip
from .conftest import RIGS
from .motion_files import write_livelink_csv
from .runs import write_body_run


class UnriggedTiny(LinearPrior):
    """The tiny prior without its skeleton: expressions only, like a face prior without a rig."""

    name = "tiny_face"
    api_version = 1
    description = "Tiny prior without a skeleton (tests)."
    prompt_template = "{prompt}"

    @dataclasses.dataclass
    class Config:
        seed: int = 0

    def load_model(self, config):
        model = make_tiny_linear_model(config.seed)
        topology = dataclasses.replace(model.topology, skin_joints=None, skin_weights=None, joint_names=(),
                                       joint_parents=())
        return dataclasses.replace(model, topology=topology, joint_mean=None, joint_basis=None), "unrigged"


@pytest.fixture(scope="module")
def plugins():
    register_plugin("geometry", TinyPrior)
    register_plugin("geometry", UnriggedTiny)
    yield
    unregister_plugin("geometry", TinyPrior.name)
    unregister_plugin("geometry", UnriggedTiny.name)


@pytest.fixture
def run(tmp_path, plugins, monkeypatch):
    return write_tiny_run(tmp_path / "run")


def _motion_glb(folder, path, frames=9, fps=30.0):
    """An animated GLB of the run's own asset, written by morph's writer: the motion file to read back."""
    record = load_run(folder)
    prior = TinyPrior()
    target = asset_target(prior, record.coefficients)
    clip = swing_clip(target, frames=frames, fps=fps, travel=0.3, expressions={"jawOpen": (0.0, 1.0)})
    write_glb(path, rest_vertices(prior, record.coefficients), prior.topology, None, target.rest_heads,
              animation=clip)
    return clip


def test_animate_writes_a_complete_animation_folder(run, tmp_path, monkeypatch, capsys):
    clip = _motion_glb(run, tmp_path / "walk.glb")
    out = tmp_path / "anim"
    assert morph(monkeypatch, "animate", run, tmp_path / "walk.glb", "-o", out, "--size", "32") == 0
    assert "wrote" in capsys.readouterr().out
    assert is_animation_folder(out)
    document = json.loads((out / ANIMATION_MARKER).read_text())
    assert document["motion"]["format"] == "gltf" and len(document["motion"]["sha256"]) == 64
    assert document["fps"] == 30.0 and document["frames"] == 9 and document["duration_s"] == pytest.approx(8 / 30)
    assert document["run"]["prior"] == "tiny"
    assert sorted(document["joints"]["driven"]) == sorted(TinyPrior().topology.joint_names)
    assert document["expressions"]["driven"] == ["jawOpen"] and document["expressions"]["undriven"] == ["roofUp"]
    assert document["joints"]["root_travel_m"] == pytest.approx([0.0, -0.3, 0.0], abs=1e-6)
    marker = json.loads((out / ".morph-folder").read_text())
    assert marker["kind"] == "animation"
    assert set(document["files"]) == {"mesh.glb", "mesh.usdc", "textures/albedo.1001.png", "textures/albedo.1002.png",
                                      "textures/orm.1001.png", "textures/orm.1002.png", "coefficients.json", "config.yaml",
                                      "clip.npz", "frames.png", "preview.gif"}
    for tile, kind in itertools.product((1001, 1002), ("albedo", "orm")):  # the run's textures, byte for byte
        assert (out / f"textures/{kind}.{tile}.png").read_bytes() == (run / f"textures/{kind}.{tile}.png").read_bytes()

    written = load_clip(out / "clip.npz")
    np.testing.assert_allclose(np.abs(np.sum(written.rotations * clip.rotations, axis=-1)), 1.0, atol=1e-5)
    jaw = written.expression_weights[:, list(written.expression_names).index("jawOpen")]
    np.testing.assert_allclose(jaw, clip.expression_weights[:, 0], atol=1e-5)
    assert_valid_gltf(out / "mesh.glb")
    assert validate_usd(out / "mesh.usdc") == []
    record = load_run(run)
    prior = TinyPrior()
    target = asset_target(prior, record.coefficients)
    expected = posed_vertices(rest_vertices(prior, record.coefficients), prior.topology, written, target)
    assert np.abs(usd_posed_points(out / "mesh.usdc", 8) - expected[8]).max() < 1e-5
    assert read_glb(out / "mesh.glb").target_names == ["jawOpen", "roofUp"]

    sheet = Image.open(out / "frames.png")
    assert sheet.size == (8 * 32, LABEL_HEIGHT + 2 * 32)  # 8 frames × (front, side) under their labels
    gif = Image.open(out / "preview.gif")
    # 0.27 s at the GIF's 25 fps: 7 frames, 40 ms each
    assert gif.format == "GIF" and gif.n_frames == document["previews"]["preview.gif"]["frames"] == 7
    assert gif.info["duration"] == 40
    assert gif.size == (2 * 32, 32)
    first, last = np.asarray(sheet)[LABEL_HEIGHT:, :32], np.asarray(sheet)[LABEL_HEIGHT:, -32:]
    assert np.abs(first.astype(int) - last).max() > 50  # the asset moved between the first and the last frame


def test_fps_and_frames_resample_and_cut_the_clip(run, tmp_path, monkeypatch):
    _motion_glb(run, tmp_path / "walk.glb")
    out = tmp_path / "anim"
    assert morph(monkeypatch, "animate", run, tmp_path / "walk.glb", "-o", out, "--size", "16", "--fps", "60",
                 "--frames", "2:10") == 0
    document = json.loads((out / ANIMATION_MARKER).read_text())
    assert document["fps"] == 60.0 and document["frames"] == 8 and document["frame_range"] == [2, 10]
    assert load_clip(out / "clip.npz").num_frames == 8


def test_morphs_own_glb_animation_keeps_its_frame_rate(run, tmp_path, monkeypatch, capsys):
    _motion_glb(run, tmp_path / "walk.glb", frames=9, fps=24.0)
    assert morph(monkeypatch, "animate", run, tmp_path / "walk.glb", "-o", tmp_path / "first", "--size", "16") == 0
    assert "gltf clip: 9 frames at 24 fps (0.33 s)" in one_line(capsys.readouterr().out)
    # the animation folder's own GLB read back: the same rate, the same frames
    assert morph(monkeypatch, "animate", run, tmp_path / "first" / "mesh.glb", "-o", tmp_path / "again",
                 "--size", "16") == 0
    assert "gltf clip: 9 frames at 24 fps (0.33 s)" in one_line(capsys.readouterr().out)
    assert json.loads((tmp_path / "again" / ANIMATION_MARKER).read_text())["fps"] == 24.0


def test_existing_output_needs_overwrite_and_only_replaces_an_animation_folder(run, tmp_path, monkeypatch, capsys):
    _motion_glb(run, tmp_path / "walk.glb")
    out = tmp_path / "anim"
    assert morph(monkeypatch, "animate", run, tmp_path / "walk.glb", "-o", out, "--size", "16") == 0
    before = folder_hash(out)
    capsys.readouterr()
    assert morph(monkeypatch, "animate", run, tmp_path / "walk.glb", "-o", out, "--size", "16") == 1
    assert one_line(capsys.readouterr().err) == (f"error: output folder {out} exists; pass --overwrite to replace it "
                                                 f"or choose another output folder")
    assert folder_hash(out) == before
    (tmp_path / "clip.fbx").write_bytes(b"Kaydara FBX Binary")  # refused for the folder before the file is read
    assert morph(monkeypatch, "animate", run, tmp_path / "clip.fbx", "-o", out) == 1
    assert "exists; pass --overwrite" in one_line(capsys.readouterr().err)
    assert morph(monkeypatch, "animate", run, tmp_path / "walk.glb", "-o", out, "--size", "16", "--overwrite") == 0
    capsys.readouterr()
    other = tmp_path / "other"  # a run folder is not an animation folder: --overwrite refuses it
    write_tiny_run(other)
    assert morph(monkeypatch, "animate", run, tmp_path / "walk.glb", "-o", other, "--overwrite") == 1
    assert "it is a morph 'run' folder, not a animation folder" in one_line(capsys.readouterr().err)


def test_refusals_are_one_line_errors(run, tmp_path, monkeypatch, capsys):
    _motion_glb(run, tmp_path / "walk.glb")
    unfinished = tmp_path / "unfinished"
    write_tiny_run(unfinished)
    (unfinished / "run.json").unlink()
    cases = [
        ((unfinished, tmp_path / "walk.glb"), f"error: run folder {unfinished} is incomplete (no run.json)"),
        ((run, tmp_path / "missing.bvh"), f"error: motion file {tmp_path / 'missing.bvh'} does not exist"),
    ]
    (tmp_path / "clip.fbx").write_bytes(b"Kaydara FBX Binary")
    cases.append(((run, tmp_path / "clip.fbx"), f"error: {tmp_path / 'clip.fbx'}: unknown motion format '.fbx'"))
    for (folder, motion), start in cases:
        assert morph(monkeypatch, "animate", folder, motion, "-o", tmp_path / "never") == 1
        err = capsys.readouterr().err
        assert one_line(err).startswith(start), err
        assert "Traceback" not in err
    assert not (tmp_path / "never").exists()
    assert morph(monkeypatch, "animate", run, tmp_path / "walk.glb", "-o", tmp_path / "never", "--frames", "5:5") == 1
    assert "selects no frame" in one_line(capsys.readouterr().err)


def test_face_capture_animates_an_unrigged_expressive_prior_and_a_skeletal_clip_is_refused(tmp_path, plugins,
                                                                                             monkeypatch, capsys):
    run = write_tiny_run(tmp_path / "face", prior=UnriggedTiny())
    ramp = np.linspace(0.0, 1.0, 6)
    csv_path = write_livelink_csv(tmp_path / "capture.csv", {"jawOpen": ramp, "eyeBlinkLeft": ramp[::-1]})
    out = tmp_path / "anim"
    assert morph(monkeypatch, "animate", run, csv_path, "-o", out, "--size", "16") == 0
    document = json.loads((out / ANIMATION_MARKER).read_text())
    assert document["joints"] == {"driven": [], "unmapped": [], "root_travel_m": [0.0, 0.0, 0.0]}
    assert document["expressions"]["driven"] == ["jawOpen"]  # the asset has no eyeBlinkLeft: not driven
    assert validate_usd(out / "mesh.usdc") == []
    assert_valid_gltf(out / "mesh.glb")
    clip = load_clip(out / "clip.npz")
    np.testing.assert_allclose(clip.expression_weights[:, 0], ramp, atol=1e-6)

    _motion_glb(write_tiny_run(tmp_path / "rigged"), tmp_path / "walk.glb")
    capsys.readouterr()
    assert morph(monkeypatch, "animate", run, tmp_path / "walk.glb", "-o", tmp_path / "never") == 1
    assert one_line(capsys.readouterr().err).startswith(
        f"error: {tmp_path / 'walk.glb'} moves a skeleton but the asset has none (an unrigged prior)")
    only_other = write_livelink_csv(tmp_path / "other.csv", {"eyeBlinkLeft": ramp})
    assert morph(monkeypatch, "animate", run, only_other, "-o", tmp_path / "never") == 1
    assert one_line(capsys.readouterr().err).startswith(f"error: {only_other}")  # nothing this asset has


@pytest.mark.slow
@pytest.mark.parametrize("rig", RIGS)
def test_animate_a_body_run_from_the_command_line(rig, body_priors, tmp_path, monkeypatch, capsys):
    prior, settings = body_priors(rig)
    coefficients = 0.4 * prior.bounds[1].detach().float()
    run = write_body_run(tmp_path / "run", prior, settings, coefficients)
    target = asset_target(prior, coefficients)
    clip = swing_clip(target, frames=10, fps=30.0, travel=0.5, expressions={"jawOpen": (0.0, 1.0)})
    rest = rest_vertices(prior, coefficients)
    write_glb(tmp_path / "motion.glb", rest, prior.topology, None, target.rest_heads, animation=clip)
    out = tmp_path / "anim"
    assert morph(monkeypatch, "animate", run, tmp_path / "motion.glb", "-o", out, "--size", "48") == 0
    assert f"wrote {out}" in one_line(capsys.readouterr().out)
    document = json.loads((out / ANIMATION_MARKER).read_text())
    assert document["frames"] == 10 and document["expressions"]["driven"] == ["jawOpen"]
    assert len(document["joints"]["driven"]) == len(target.joint_names)
    assert_valid_gltf(out / "mesh.glb")
    assert validate_usd(out / "mesh.usdc") == []
    written = load_clip(out / "clip.npz")
    expected = posed_vertices(rest, prior.topology, written, target, [5])[0]
    assert np.abs(usd_posed_points(out / "mesh.usdc", 5) - expected).max() < 1e-4
    assert read_glb(out / "mesh.glb").target_names[-2:] == ["pc1", "pc2"]  # the run's shape keys kept
    assert Image.open(out / "frames.png").size == (8 * 48, LABEL_HEIGHT + 2 * 48)
