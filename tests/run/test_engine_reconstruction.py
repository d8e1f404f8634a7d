"""The image-reconstruction objective: reference folders, a fixed frame, fits that lower the loss."""

from __future__ import annotations

import json

import pytest
import torch

from morph.errors import ConfigError
from morph.render.cameras import normalization, normalize_vertices, orbit_cameras, project_to_clip
from morph.render.pipeline import TextureAlbedo, render_views
from morph.render.shading import camera_lights
from morph.run.engine import run
from morph.run.reconstruction import load_reference, reframe, write_reference
from morph.run.session import build_session
from morph.run.steplog import read_log
from morph.testing.tiny_prior import TinyPrior, tiny_textures
from morph_renderers.torch_raster import TorchRenderer

TRUTH = torch.tensor([1.5, -1.0, 0.8, -1.5])


def _cameras():
    return orbit_cameras([0.0, 90.0, 180.0, 270.0], 20.0, 40.0, 1.6)


@pytest.fixture
def reference(tmp_path):
    prior = TinyPrior()
    albedo = TextureAlbedo.from_topology(prior.topology, tiny_textures(prior.topology))
    return write_reference(tmp_path / "reference", prior, TRUTH, _cameras(), TorchRenderer(), 48, albedo=albedo)


def test_a_reference_folder_reads_back(reference):
    document = json.loads((reference / "cameras.json").read_text())
    assert document["format"] == "morph-reference" and len(document["views"]) == 4
    loaded = load_reference(reference)
    assert torch.allclose(loaded.cameras.world_to_clip, _cameras().world_to_clip)
    assert loaded.rgb.shape == (4, 3, 48, 48) and loaded.alpha.shape == (4, 1, 48, 48)
    assert loaded.alpha.max() == 1.0 and loaded.alpha.min() == 0.0  # the object and the background
    assert loaded.metadata["coefficients"] == pytest.approx(TRUTH.tolist())


def test_a_missing_reference_says_how_to_make_one(tmp_path):
    with pytest.raises(ConfigError, match="write_reference"):
        load_reference(tmp_path)


def test_reframed_cameras_keep_the_reference_frame(reference):
    """The clip coordinates of any shape are those of the reference frame, whatever its own bbox."""
    loaded = load_reference(reference)
    verts = TinyPrior().vertices(torch.tensor([[-1.0, 1.0, 0.5, 0.5]]))[0] + torch.tensor([0.02, -0.01, 0.03])
    center, scale = normalization(verts)
    cameras, light = reframe(loaded.cameras, loaded.light, (loaded.center, loaded.scale), (center, scale))
    expected = project_to_clip(normalize_vertices(verts, loaded.center, loaded.scale), loaded.cameras.world_to_clip)
    actual = project_to_clip(normalize_vertices(verts, center, scale), cameras.world_to_clip)
    assert torch.allclose(actual, expected, atol=1e-5)
    eye_world = cameras.eye_world * scale + center
    assert torch.allclose(eye_world, loaded.cameras.eye_world * loaded.scale + loaded.center, atol=1e-5)
    assert torch.allclose(light.position * scale + center, loaded.light.position * loaded.scale + loaded.center,
                          atol=1e-5)


def test_the_objective_sees_position_and_size(reference, tiny_config, tmp_path):
    session = build_session(tiny_config(tmp_path / "x", "run.objective=reconstruction", f"run.reference={reference}"))
    prior, objective = session.prior, session.objective

    def loss(verts):
        views = objective.views(0, session.generators, verts)
        albedo = TextureAlbedo.from_topology(prior.topology, tiny_textures(prior.topology))
        rendered = render_views(verts, prior.topology, views.cameras, session.renderer, (48, 48), albedo=albedo,
                                background=views.conditions.background_color, light=views.conditions.light,
                                frame=views.frame)
        return float(objective.loss(rendered, views, 0, session.generators).loss)

    truth = prior.vertices(TRUTH[None])[0]
    assert loss(truth) < 1e-4
    assert loss(truth + torch.tensor([0.0, 0.0, 0.02])) > 20 * loss(truth) + 1e-3  # 2 cm higher
    assert loss(truth * 1.1) > 20 * loss(truth) + 1e-3  # 10 % larger, same proportions


def test_a_reconstruction_run_lowers_its_loss(reference, tiny_config, tmp_path):
    folder = run(tiny_config(tmp_path / "fit", "run.objective=reconstruction", f"run.reference={reference}",
                             "run.prompt=''", "optim.iterations=12", "optim.lr_coefficients=0.1"), progress=False)
    log = read_log(folder / "log.jsonl")
    assert log[-1]["loss"] < 0.7 * log[0]["loss"]
    assert all(r["resolution"] == 48 and r["t"] == [] and r["grad_norm_cond"] is None for r in log)
    assert (folder / "mesh.glb").is_file()


def test_write_reference_renders_what_render_views_renders(reference):
    prior = TinyPrior()
    verts = prior.vertices(TRUTH[None])[0]
    albedo = TextureAlbedo.from_topology(prior.topology, tiny_textures(prior.topology))
    expected = render_views(verts, prior.topology, _cameras(), TorchRenderer(), (48, 48), albedo=albedo,
                            background=torch.ones(3), light=camera_lights(_cameras()))
    loaded = load_reference(reference)
    assert (loaded.rgb - expected.rgb).abs().max() <= 1 / 255 + 1e-6  # only the 8-bit rounding
