"""`morph eval` end to end on tiny models: two prompts run by the real engine, one baseline folder of
OBJ files, scored with a tiny exported CLIP; report.json, report.md (both tables) and the grids."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from PIL import Image

from morph.batch.prompts import slugify
from morph.errors import EvaluationError
from morph_cli.testing import run_cli
from morph.testing.tiny_prior import TINY_EXAMPLE_RUN

pytestmark = pytest.mark.slow  # tiny runs, a tiny CLIP export, 224-px renders: ~30 s on 2 cores

PROMPTS = ["a knight", "an old cat"]
TINY_OVERRIDES = list(TINY_EXAMPLE_RUN)


@pytest.fixture(scope="module")
def tiny_models(tmp_path_factory):
    from morph_diffusion.tiny import write_tiny_models

    return write_tiny_models(tmp_path_factory.mktemp("eval-diffusion") / "tiny")


def _prompt_set(folder):
    path = folder / "prompts.csv"
    path.write_text("prompt,seed\n" + "".join(f"{p},{i + 3}\n" for i, p in enumerate(PROMPTS)))
    return path


def _baseline_folder(folder):
    """Another tool's exports: vertex-coloured OBJ boxes (y-up, as OBJ files are) named by the prompt's slug."""
    folder.mkdir()
    for prompt, rgb in zip(PROMPTS, [(200, 40, 40), (40, 40, 200)]):
        box = trimesh.creation.box(extents=(0.5, 1.0, 0.3))
        box.visual.vertex_colors = np.tile([*rgb, 255], (len(box.vertices), 1)).astype(np.uint8)
        box.export(folder / f"{slugify(prompt)}.obj")
    return folder


def _args(tiny_models, exported_clip, out, prompts, baseline, *extra):
    return ["eval", "-o", out, "--prompts", prompts, "--baseline", f"boxes={baseline}", "--model", exported_clip,
            *extra, *TINY_OVERRIDES, f"diffusion.model={tiny_models.sd15}"]


def test_eval_runs_scores_and_reports_table_5_1(tiny_models, exported_clip, tmp_path):
    prompts, baseline, out = _prompt_set(tmp_path), _baseline_folder(tmp_path / "boxes"), tmp_path / "eval"
    result = run_cli(*_args(tiny_models, exported_clip, out, prompts, baseline))
    assert result.exit_code == 0, (result.output, result.exception)
    report = json.loads((out / "report.json").read_text())

    assert report["systems"] == ["boxes", "morph"]
    assert report["protocol"]["views"] == "orthographic" and report["protocol"]["size"] == 224
    assert report["runs"]["made"] == 2 and report["left_out"] == []
    assert [p["prompt"] for p in report["prompts"]] == PROMPTS
    assert [p["seed"] for p in report["prompts"]] == [3, 4]  # the table's seed column reached the runs
    table = {row["system"]: row for row in report["table"]}
    assert sum(row["win_ratio_color"] for row in table.values()) == pytest.approx(1.0)
    for system in ("boxes", "morph"):
        mine = [s for p in report["prompts"] for s in p["scores"] if s["system"] == system]
        assert len(mine) == 2
        assert table[system]["mean_color"] == pytest.approx(sum(s["color"] for s in mine) / 2)

    # the numbers are the metric's MV-CLIP of the orthographic renders of each mesh
    from morph.registry import get_plugin_class
    from morph.scoring.score import load_scoring_input, render_color_and_shape
    from morph_metrics.mvclip import MVCLIPMetric

    renderer = get_plugin_class("renderer", "torch")(get_plugin_class("renderer", "torch").Config())
    metric = MVCLIPMetric(MVCLIPMetric.Config(model=str(exported_clip)))
    first = report["prompts"][0]
    for entry in first["scores"]:
        color, shape = render_color_and_shape(load_scoring_input(entry["path"]), renderer, 224, "orthographic")
        assert entry["color"] == pytest.approx(metric.score(color, PROMPTS[0]), rel=1e-6)
        assert entry["shape"] == pytest.approx(metric.score(shape, PROMPTS[0]), rel=1e-6)
    assert first["scores"][1]["path"] == str(out / "runs" / "0000-a-knight")

    markdown = (out / "report.md").read_text()
    assert "## Table 5.1" in markdown and "## Per prompt" in markdown
    assert "| boxes |" in markdown and "| morph |" in markdown
    assert "| 0 | a knight | 3 |" in markdown and "| 1 | an old cat | 4 |" in markdown

    # one Fig. 5.2 grid per prompt: rows = systems, columns = 4 views × colour/shape
    for row in report["prompts"]:
        grid = Image.open(out / row["grid"])
        assert grid.size[0] == 180 + 8 * 224 and grid.size[1] > 2 * 224
        pixels = np.asarray(grid.convert("RGB")).astype(int)
        bottom_of_boxes = pixels[-224 - 112, 180 + 112]  # boxes' row (first), front colour view, centre
        assert bottom_of_boxes[0] != bottom_of_boxes[2]  # coloured, not grey
        shape_view = pixels[-224 - 112, 180 + 4 * 224 + 112]
        assert shape_view[0] == shape_view[1] == shape_view[2]  # textureless: grey shading
    assert sorted(p.name for p in (out / "grids").iterdir()) == ["0000-a-knight.png", "0001-an-old-cat.png"]

    # again: the finished runs are reused (batch's rules), the report is the same
    again = run_cli(*_args(tiny_models, exported_clip, out, prompts, baseline, "--json"))
    assert again.exit_code == 0, (again.output, again.exception)
    second = json.loads((out / "report.json").read_text())
    assert second["runs"]["skipped"] == 2 and second["runs"]["made"] == 0
    assert second["table"] == report["table"]


def test_a_missing_baseline_mesh_is_reported_before_anything_runs(tiny_models, exported_clip, tmp_path):
    prompts, baseline, out = _prompt_set(tmp_path), _baseline_folder(tmp_path / "boxes"), tmp_path / "eval"
    (baseline / "an-old-cat.obj").unlink()
    result = run_cli(*_args(tiny_models, exported_clip, out, prompts, baseline))
    assert isinstance(result.exception, EvaluationError)
    message = str(result.exception)
    assert "\n" not in message and message.startswith("baseline meshes missing: 'boxes'")
    assert "lacks 1 of 2: 'an old cat'" in message
    assert "an-old-cat.obj" in message and "--skip-missing" in message
    assert not (out / "runs").exists()  # nothing ran

    result = run_cli(*_args(tiny_models, exported_clip, out, prompts, baseline, "--skip-missing"))
    assert result.exit_code == 0, (result.output, result.exception)
    report = json.loads((out / "report.json").read_text())
    assert [p["prompt"] for p in report["prompts"]] == ["a knight"]
    assert [(e["prompt"], e["missing"]) for e in report["left_out"]] == [("an old cat", ["boxes"])]
    assert "## Left out" in (out / "report.md").read_text()
    assert (out / "grids" / "0001-an-old-cat.png").is_file()  # its grid still shows morph's row
