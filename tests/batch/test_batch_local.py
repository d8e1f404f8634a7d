"""``morph batch`` in-process: folders, index, skipping, failures, a killed driver — real tiny runs."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from PIL import Image
from typer.testing import CliRunner

from morph.batch import run_batch

from .helpers import (KILL_MARKER_ENV, TINY_OVERRIDES, assert_every_row_complete_once, coefficients,
                      environment_with, index_records, write_prompts)

pytestmark = pytest.mark.slow


def _cli_args(tiny_models) -> list[str]:
    """The tiny settings as a user would type them: plugin options plus KEY=VALUE overrides."""
    dotlist = [item for item in TINY_OVERRIDES if not item.startswith(("geometry.name", "diffusion.name"))]
    return ["--geom", "example", "--diffusion", "sd15", "--diffusion-path", str(tiny_models.sd15), *dotlist]


def test_cli_makes_one_folder_per_row_and_a_rerun_skips_them(tmp_path, tiny_models, tiny_resolve):
    from morph_cli.app import app

    prompts = write_prompts(tmp_path / "prompts.txt", ["a knight", "# not a row", "a horse", "a small boat"])
    out = tmp_path / "out"
    names = ["0000-a-knight", "0001-a-horse", "0002-a-small-boat"]
    result = CliRunner().invoke(app, ["batch", str(prompts), "-o", str(out), *_cli_args(tiny_models)])
    assert result.exit_code == 0, result.output
    assert "3 made, 0 skipped, 0 failed" in result.output
    assert_every_row_complete_once(out, names)
    records = index_records(out)
    assert [(r["row"], r["status"], r["attempt"]) for r in records] == [(0, "complete", 1), (1, "complete", 1),
                                                                         (2, "complete", 1)]
    assert all(r["output"] == str(out / r["name"]) and r["time_s"] > 0 and r["error"] == "" for r in records)
    sheet = Image.open(out / "contact_sheet.png")
    turntable = Image.open(out / names[0] / "turntable.png")
    assert sheet.width == 3 * 384
    assert sheet.height == round(384 * turntable.height / turntable.width) + 18

    marker_times = {name: (out / name / "run.json").stat().st_mtime_ns for name in names}
    again = CliRunner().invoke(app, ["batch", str(prompts), "-o", str(out), "--json", *_cli_args(tiny_models)])
    assert again.exit_code == 0, again.output
    summary = json.loads(again.stdout)
    assert summary["counts"] == {"rows": 3, "made": 0, "skipped": 3, "failed": 0}
    assert len(index_records(out)) == 3  # nothing was attempted
    assert {name: (out / name / "run.json").stat().st_mtime_ns for name in names} == marker_times

    # folders are the truth: rows done but never recorded (a driver killed before it appended) are recorded
    (out / "index.jsonl").unlink()
    assert run_batch(prompts, out, resolve=tiny_resolve, progress=False).counts["skipped"] == 3
    assert [(r["name"], r["status"], r["attempt"]) for r in index_records(out)] == [(n, "complete", 0) for n in names]

    # a row of a batch is the same asset as a plain run of the same configuration
    from morph.run.engine import run

    alone = run(tiny_resolve(["run.prompt='a horse'", f"run.output={tmp_path / 'alone'}"]), progress=False)
    assert coefficients(alone) == coefficients(out / "0001-a-horse")


def test_a_failing_row_is_recorded_and_retried_while_the_others_finish(tmp_path, tiny_resolve):
    prompts = tmp_path / "prompts.csv"
    prompts.write_text("prompt,geometry.rings,diffusion.model\n"
                       "a knight,,\n"
                       "a horse,many,\n"                     # invalid value: fails before anything runs
                       f"a boat,,{tmp_path / 'no-weights'}\n"  # fails inside the worker
                       "a tower,,\n")
    out = tmp_path / "out"
    summary = run_batch(prompts, out, resolve=tiny_resolve, retries=1, progress=False)
    assert [(r.name, r.status, r.attempts) for r in summary.rows] == [
        ("0000-a-knight", "complete", 1), ("0001-a-horse", "invalid", 1),
        ("0002-a-boat", "failed", 2), ("0003-a-tower", "complete", 1)]
    by_row = {}
    for record in index_records(out):
        by_row.setdefault(record["row"], []).append(record)
    assert [r["status"] for r in by_row[1]] == ["invalid"]
    assert "geometry.rings" in by_row[1][0]["error"] and "prompts.csv:3" in by_row[1][0]["error"]
    assert [(r["status"], r["attempt"]) for r in by_row[2]] == [("failed", 1), ("failed", 2)]
    assert all("no-weights" in r["error"] and r["traceback"] for r in by_row[2])
    assert Image.open(out / "contact_sheet.png").width == 4 * 384

    # the user fixes the two cells and runs the same command again: only those rows run
    prompts.write_text("prompt,geometry.rings,diffusion.model\na knight,,\na horse,4,\na boat,,\na tower,,\n")
    summary = run_batch(prompts, out, resolve=tiny_resolve, retries=1, progress=False)
    assert summary.counts == {"rows": 4, "made": 2, "skipped": 2, "failed": 0}
    assert_every_row_complete_once(out, ["0000-a-knight", "0001-a-horse", "0002-a-boat", "0003-a-tower"])


def test_killing_the_driver_mid_row_loses_only_that_row_and_a_rerun_resumes_it(tmp_path, tiny_models, tiny_resolve,
                                                                               kill_hook_site):
    prompts = write_prompts(tmp_path / "prompts.txt", ["a knight", "a knight"])
    out = tmp_path / "out"
    marker = tmp_path / "kill-once"
    marker.touch()
    command = [sys.executable, "-m", "morph_cli", "batch", str(prompts), "-o", str(out), *_cli_args(tiny_models)]
    killed = subprocess.run(command, capture_output=True, text=True, timeout=300,
                            env=environment_with(PYTHONPATH=os.pathsep.join(filter(None, [str(kill_hook_site), os.environ.get("PYTHONPATH")])),
                                                 **{KILL_MARKER_ENV: str(marker)}))
    assert killed.returncode == -9, killed.stderr
    assert not marker.exists()
    assert (out / "0000-a-knight" / "checkpoint.pt").is_file() and not (out / "0000-a-knight" / "run.json").exists()
    assert not (out / "0001-a-knight").exists()

    summary = run_batch(prompts, out, resolve=tiny_resolve, progress=False)  # the same settings, in-process
    assert summary.counts == {"rows": 2, "made": 2, "skipped": 0, "failed": 0}
    assert_every_row_complete_once(out, ["0000-a-knight", "0001-a-knight"])
    records = index_records(out)
    assert [(r["name"], r["resumed"]) for r in records] == [("0000-a-knight", True), ("0001-a-knight", False)]
    # the resumed row is the asset an uninterrupted run of the same prompt and seed makes
    assert coefficients(out / "0000-a-knight") == coefficients(out / "0001-a-knight")


def test_score_puts_mvclip_of_each_row_into_the_index_also_for_rows_made_earlier(tmp_path, tiny_resolve, tiny_clip):
    from morph.config import create_plugin
    from morph.scoring.score import ScoreTarget, score_targets

    prompts = write_prompts(tmp_path / "prompts.txt", ["a knight"])
    out = tmp_path / "out"
    run_batch(prompts, out, resolve=tiny_resolve, progress=False)
    assert index_records(out)[0]["score"] is None

    def resolve(dotlist, values=None):
        return tiny_resolve([f"metric.model={tiny_clip}", *dotlist], values)
    summary = run_batch(prompts, out, resolve=resolve, score=True, progress=False)
    assert summary.counts == {"rows": 1, "made": 0, "skipped": 1, "failed": 0}  # scored, not re-made
    record = index_records(out)[-1]
    assert record["status"] == "complete" and record["error"] == ""
    config = resolve([])
    expected = score_targets([ScoreTarget(out / "0000-a-knight", "a knight")], create_plugin(config, "metric"),
                             create_plugin(config, "renderer"))[0]
    assert record["score"] == {"color": expected["color"], "shape": expected["shape"]}
    assert summary.rows[0].score == record["score"]


def test_seed_option_seeds_every_row_and_a_rows_own_seed_wins(tmp_path, tiny_models):
    from omegaconf import OmegaConf

    from morph_cli.app import app

    prompts = tmp_path / "prompts.csv"
    prompts.write_text("prompt,seed\na knight,\na horse,3\n")
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["batch", str(prompts), "-o", str(out), "--seed", "7", *_cli_args(tiny_models)])
    assert result.exit_code == 0, result.output
    seeds = [OmegaConf.load(out / name / "config.yaml").run.seed for name in ("0000-a-knight", "0001-a-horse")]
    assert seeds == [7, 3]
