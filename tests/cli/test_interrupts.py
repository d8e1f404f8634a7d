"""Ctrl-C on real ``morph`` processes: the first stops at the next safe point, two stop at once; either way
exit status 130, one line saying what was kept and how to go on, no traceback, and no half-written file.

Each test starts ``morph`` with the tiny test plugins as a subprocess (``morph_cli.testing.MorphProcess``),
waits for a file the command writes (a checkpoint, a finished row) and sends SIGINT as a terminal's Ctrl-C does. The
waits are on files with generous limits, never on time, so a loaded 2-core machine only makes them slower.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from morph_cli.testing import WAIT_S, MorphProcess, no_half_written

pytestmark = pytest.mark.slow  # each starts a Python process that imports torch: ~10 s apiece on 2 cores

SMALL = ["--device", "cpu", "schedule.low_resolution=32", "schedule.high_resolution=64",
         "schedule.low_resolution_steps=1", "appearance.log2_table_size=10", "run.texture_resolution=32",
         "run.turntable_resolution=32", "run.preview_every=0", "run.checkpoint_every=1"]


def _checkpoint_step(folder: Path) -> int:
    from morph.run.checkpoint import load_checkpoint

    return load_checkpoint(folder).step


def _run_args(folder: Path, iterations: int) -> list[str]:
    return ["run", "--geom", "tiny", "--diffusion", "fake", "-p", "a house", "-o", folder, "-n", iterations, *SMALL]


@pytest.mark.parametrize("presses", [1, 2])
def test_ctrl_c_during_a_run_keeps_a_checkpoint_that_resumes(tmp_path, presses):
    folder = tmp_path / "run"
    morph = MorphProcess(tmp_path, *_run_args(folder, 100_000))
    morph.wait_for(folder / "checkpoint.pt")
    code = morph.ctrl_c(presses)
    err = morph.stderr()
    assert code == 130, err
    assert "Traceback" not in err
    assert f"morph run --resume -o {folder}" in " ".join(err.split())  # the one line says how to go on
    assert ("stopped at once" in err) == (presses == 2)
    assert no_half_written(folder) == []
    step = _checkpoint_step(folder)  # the checkpoint in the folder loads: the old one or the new one, whole
    assert step >= 1 and not (folder / "run.json").exists()
    resumed = MorphProcess(tmp_path, *_run_args(folder, step + 1), "--resume")
    assert resumed.process.wait(timeout=WAIT_S) == 0, resumed.stderr()
    assert (folder / "run.json").is_file()


def test_two_ctrl_c_while_a_run_writes_its_outputs_leave_no_mixed_folder(tmp_path):
    folder = tmp_path / "run"
    morph = MorphProcess(tmp_path, *_run_args(folder, 2))
    # the steps are done once the first output is being written; a fast machine may finish first (then 0)
    morph.wait_for(folder, lambda p: morph.process.poll() is not None or (p / "field.pt").exists()
                   or (p / "textures").exists())
    code = morph.ctrl_c(2)
    err = morph.stderr()
    assert code in (0, 130), err  # it may have finished in between
    assert "Traceback" not in err
    assert no_half_written(folder) == []
    if code == 130:
        assert not (folder / "run.json").exists()  # run.json is written last: the folder says it is unfinished
        assert "Continue with" in err or "start it again" in err
    else:
        assert (folder / "run.json").is_file()


def _batch_args(prompts: Path, out: Path) -> list[str]:
    return ["batch", prompts, "-o", out, "geometry.name=tiny", "diffusion.name=fake", "optim.iterations=3",
            *SMALL[2:], "run.device=cpu"]  # SMALL less its --device cpu


@pytest.mark.parametrize("presses", [1, 2])
def test_ctrl_c_during_a_batch_is_no_row_failure_and_keeps_the_finished_rows(tmp_path, presses):
    from morph.batch.runfolder import is_complete

    prompts, out = tmp_path / "prompts.txt", tmp_path / "batch"
    prompts.write_text("a house\na tree\na boat\na lamp\n")
    morph = MorphProcess(tmp_path, *_batch_args(prompts, out))
    morph.wait_for(out, lambda p: any(p.glob("*/run.json")))  # the first row finished
    code = morph.ctrl_c(presses)
    err = morph.stderr()
    assert code == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert "the same `morph batch` command again" in " ".join(err.split())
    finished = [folder for folder in out.iterdir() if (folder / "run.json").is_file()]
    assert finished and all(is_complete(folder) for folder in finished)
    assert no_half_written(out) == []
    records = [json.loads(line) for line in (out / "index.jsonl").read_text().splitlines() if line.strip()]
    assert all(record.get("status") != "failed" for record in records), records  # Ctrl-C is no row failure
    again = MorphProcess(tmp_path, *_batch_args(prompts, out))
    assert again.process.wait(timeout=WAIT_S) == 0, again.stderr()
    assert sum(is_complete(folder) for folder in out.iterdir() if folder.is_dir()) == 4
