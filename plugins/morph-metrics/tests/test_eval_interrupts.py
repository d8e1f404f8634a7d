"""Ctrl-C on a real `morph eval` process: its runs are morph batch's, so the same rule holds — the first
Ctrl-C lets the row in progress checkpoint, a second stops at once; exit 130, no traceback, the row is no
failure (never retried, never counted), and no report is written half."""

from __future__ import annotations

import json

import pytest
import trimesh

from morph.batch.prompts import slugify
from morph_cli.testing import MorphProcess, no_half_written

pytestmark = pytest.mark.slow  # a Python process with torch and the tiny CLIP: ~20 s on 2 cores

PROMPTS = ["a knight", "an old cat", "a red boat"]
#: a few steps at a few pixels, a checkpoint every step (the row in progress keeps one when stopped)
SMALL = ["schedule.low_resolution=32", "schedule.high_resolution=64", "schedule.low_resolution_steps=1",
         "appearance.log2_table_size=10", "run.texture_resolution=32", "run.turntable_resolution=32",
         "run.preview_every=0", "run.checkpoint_every=1"]


@pytest.mark.parametrize("presses", [1, 2])
def test_ctrl_c_during_evals_runs_stops_with_130_and_no_report(exported_clip, tmp_path, presses):
    prompts, boxes, out = tmp_path / "prompts.txt", tmp_path / "boxes", tmp_path / "eval"
    prompts.write_text("".join(f"{p}\n" for p in PROMPTS))
    boxes.mkdir()
    for prompt in PROMPTS:
        trimesh.creation.box().export(boxes / f"{slugify(prompt)}.obj")
    morph = MorphProcess(tmp_path, "eval", "-o", out, "--prompts", prompts, "--baseline", f"boxes={boxes}",
                  "--model", exported_clip, "--geom", "tiny", "--diffusion", "fake", "optim.iterations=3",
                  *SMALL, "run.device=cpu")
    morph.wait_for(out / "runs", lambda p: any(p.glob("*/run.json")))  # the first row finished
    code = morph.ctrl_c(presses)
    err = morph.stderr()
    assert code == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert "the same `morph eval` command again" in " ".join(err.split())
    assert not (out / "report.json").exists() and not (out / "report.md").exists()
    assert no_half_written(out) == []
    index = out / "runs" / "index.jsonl"
    records = [json.loads(line) for line in index.read_text().splitlines() if line.strip()] if index.exists() else []
    assert all(record.get("status") != "failed" for record in records), records
