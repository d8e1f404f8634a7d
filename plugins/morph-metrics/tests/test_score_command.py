"""`morph score`: meshes from other tools and morph run folders, rendered and scored; --compare."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import torch
import trimesh
from PIL import Image

from morph.errors import MorphError
from morph.scoring.compare import win_ratios
from morph_cli.testing import run_cli

pytestmark = pytest.mark.slow  # the session fixture exports a tiny CLIP (~10 s on 2 cores)


def coloured_mesh(path, rgb=(200, 60, 40)):
    """A GLB as another tool writes it: a textured box next to a vertex-coloured sphere."""
    box = trimesh.creation.box(extents=(0.6, 0.4, 1.0))
    texture = Image.fromarray(np.tile(np.linspace(0, 255, 8, dtype=np.uint8)[:, None, None], (1, 8, 3)))
    material = trimesh.visual.material.PBRMaterial(baseColorTexture=texture, baseColorFactor=[255, 255, 255, 255])
    box.visual = trimesh.visual.TextureVisuals(uv=np.random.default_rng(0).random((len(box.vertices), 2)),
                                               material=material)
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.3)
    sphere.visual.vertex_colors = np.tile([*rgb, 255], (len(sphere.vertices), 1)).astype(np.uint8)
    sphere.apply_translation([0.0, 0.8, 0.0])
    trimesh.Scene([box, sphere]).export(path)
    return path


def coloured_box(path, rgb):
    """A vertex-coloured box (12 triangles: quick to render at 224 px)."""
    box = trimesh.creation.box(extents=(0.6, 0.4, 1.0))
    box.visual.vertex_colors = np.tile([*rgb, 255], (len(box.vertices), 1)).astype(np.uint8)
    box.export(path)
    return path


def score_by_hand(path, prompt, exported_clip, projection="orthographic"):
    """The same pipeline through the library: load, render turntables, score both sets."""
    from morph.registry import get_plugin_class
    from morph.scoring.score import load_scoring_input, render_color_and_shape
    from morph_metrics.mvclip import MVCLIPMetric

    renderer = get_plugin_class("renderer", "torch")(get_plugin_class("renderer", "torch").Config())
    color, shape = render_color_and_shape(load_scoring_input(path), renderer, 224, projection)
    metric = MVCLIPMetric(MVCLIPMetric.Config(model=str(exported_clip)))
    return color, shape, metric.score(color, prompt), metric.score(shape, prompt)


def test_a_glb_written_by_trimesh_is_scored(exported_clip, tmp_path):
    mesh = coloured_mesh(tmp_path / "baseline.glb")
    result = run_cli("score", mesh, "--prompt", "an old cat", "--model", exported_clip,
                     "--json", tmp_path / "scores.json", "--csv", tmp_path / "scores.csv")
    assert result.exit_code == 0, (result.output, result.exception)
    (row,) = json.loads((tmp_path / "scores.json").read_text())["results"]
    assert row["kind"] == "mesh" and sorted(row["albedo"].split("+")) == ["texture", "vertex colours"]
    color, shape, expected_color, expected_shape = score_by_hand(mesh, "an old cat", exported_clip)
    assert color.shape == shape.shape == (4, 3, 224, 224)
    assert not np.allclose(color.numpy(), shape.numpy())  # the albedo reached the colour renders
    assert row["color"] == pytest.approx(expected_color, rel=1e-6)
    assert row["shape"] == pytest.approx(expected_shape, rel=1e-6)
    with open(tmp_path / "scores.csv", newline="") as handle:
        (csv_row,) = list(csv.DictReader(handle))
    assert float(csv_row["color"]) == pytest.approx(row["color"])
    assert "an old cat" in result.output


@pytest.mark.parametrize("views, projection", [("ortho", "orthographic"), ("perspective", "perspective")])
def test_views_are_orthographic_by_default_and_perspective_on_request(exported_clip, tmp_path, views, projection):
    mesh = coloured_box(tmp_path / "box.glb", (200, 60, 40))
    args = ["score", mesh, "-p", "an old cat", "--model", exported_clip, "--json", tmp_path / "scores.json"]
    result = run_cli(*(args + ["--views", views] if views == "perspective" else args))
    assert result.exit_code == 0, (result.output, result.exception)
    report = json.loads((tmp_path / "scores.json").read_text())
    assert report["views"] == projection
    color, shape, expected_color, expected_shape = score_by_hand(mesh, "an old cat", exported_clip, projection)
    assert report["results"][0]["color"] == pytest.approx(expected_color, rel=1e-6)
    other = "perspective" if projection == "orthographic" else "orthographic"
    assert report["results"][0]["color"] != pytest.approx(score_by_hand(mesh, "an old cat", exported_clip, other)[2],
                                                           rel=1e-6)


def test_an_obj_with_its_texture_is_scored(exported_clip, tmp_path):
    mesh = trimesh.creation.box(extents=(0.6, 0.4, 1.0))
    texture = Image.fromarray(np.full((8, 8, 3), (30, 160, 90), dtype=np.uint8))
    mesh.visual = trimesh.visual.TextureVisuals(uv=np.full((len(mesh.vertices), 2), 0.5), image=texture)
    mesh.export(tmp_path / "box.obj")
    result = run_cli("score", tmp_path / "box.obj", "-p", "a green box", "--model", exported_clip,
                     "--json", tmp_path / "scores.json")
    assert result.exit_code == 0, (result.output, result.exception)
    (row,) = json.loads((tmp_path / "scores.json").read_text())["results"]
    assert row["albedo"] == "texture" and np.isfinite([row["color"], row["shape"]]).all()


def test_a_run_folder_is_scored_with_its_own_prompt(exported_clip, tmp_path):
    from omegaconf import OmegaConf

    from morph.prior import box_inverse
    from morph.run.writer import write_run_outputs
    from morph.testing.tiny_prior import TinyPrior, registered_tiny_prior, tiny_textures

    prior = TinyPrior()
    coefficients = torch.tensor([0.5, -0.3, 0.2, 0.1])
    config = OmegaConf.create({"geometry": {"name": "tiny", "seed": 0}, "run": {"prompt": "a tiny house"}})
    folder = write_run_outputs(tmp_path / "run", prior, coefficients, box_inverse(coefficients, *prior.bounds),
                               tiny_textures(prior.topology), config=config)
    with registered_tiny_prior():
        result = run_cli("score", folder, "--model", exported_clip, "--json", tmp_path / "scores.json")
    assert result.exit_code == 0, (result.output, result.exception)
    (row,) = json.loads((tmp_path / "scores.json").read_text())["results"]
    assert (row["kind"], row["prompt"]) == ("run", "a tiny house")
    assert row["color"] != row["shape"]


def test_compare_prints_win_ratios_consistent_with_the_scores(exported_clip, tmp_path):
    colours = {"red": (220, 30, 30), "blue": (30, 30, 220)}  # two methods
    prompts = ["a red ball", "a blue ball"]
    lines = ["method,prompt,path"]
    for method, rgb in colours.items():
        for i, prompt in enumerate(prompts):
            coloured_box(tmp_path / f"{method}{i}.glb", rgb)
            lines.append(f"{method},{prompt},{method}{i}.glb")
    (tmp_path / "compare.csv").write_text("\n".join(lines) + "\n")
    result = run_cli("score", "--compare", tmp_path / "compare.csv", "--model", exported_clip,
                     "--json", tmp_path / "compare.json")
    assert result.exit_code == 0, (result.output, result.exception)
    report = json.loads((tmp_path / "compare.json").read_text())
    assert len(report["results"]) == 4
    for kind in ("color", "shape"):
        scores = {(r["method"], r["prompt"]): r[kind] for r in report["results"]}
        expected = win_ratios(scores)
        assert {s["method"]: s[f"win_ratio_{kind}"] for s in report["summary"]} == pytest.approx(expected)
        assert sum(expected.values()) == pytest.approx(1.0)
    assert "win ratio" in result.output


def test_prompts_file_maps_paths_to_prompts(exported_clip, tmp_path):
    coloured_box(tmp_path / "a.glb", (200, 20, 20))
    coloured_box(tmp_path / "b.glb", (20, 20, 200))
    (tmp_path / "prompts.json").write_text(json.dumps({"a.glb": "a red thing", "b.glb": "a blue thing"}))
    result = run_cli("score", "--prompts", tmp_path / "prompts.json", "--model", exported_clip,
                     "--json", tmp_path / "scores.json")
    assert result.exit_code == 0, (result.output, result.exception)
    rows = json.loads((tmp_path / "scores.json").read_text())["results"]
    assert sorted(r["prompt"] for r in rows) == ["a blue thing", "a red thing"]


@pytest.mark.parametrize("args, message", [
    (["--prompt", "x", "--prompts", "p.json"], "cannot be combined"),
    ([], "nothing to score"),
    (["mesh.glb"], "no prompt for"),
    (["mesh.glb", "-p", "x", "--size", "128"], "below 224"),
    (["mesh.glb", "-p", "x", "--views", "fisheye"], "--views 'fisheye' is not ortho or perspective"),
])
def test_usage_errors_say_what_to_do(exported_clip, tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    coloured_box(tmp_path / "mesh.glb", (200, 20, 20))
    (tmp_path / "p.json").write_text("{}")
    result = run_cli("score", *args, "--model", exported_clip)
    assert isinstance(result.exception, MorphError), result.output
    assert message in str(result.exception)
