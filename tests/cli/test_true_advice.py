"""Every refusal says what is wrong and a fix that works: the fix is run here where it can be."""

from __future__ import annotations

import json

import pytest
import torch

from morph.registry import closest_match
from tests.cli.helpers import folder_hash, morph
from tests.cli.test_faults import TINY, error_line


@pytest.fixture(autouse=True)
def _tiny_plugins_here(tiny_plugins, monkeypatch, tmp_path):
    """The tiny test plugins registered (morph's pytest plugin), in a fresh current folder."""
    monkeypatch.chdir(tmp_path)


def message(capsys) -> str:
    return error_line(capsys).removeprefix("error: ")


@pytest.fixture
def kept_run(monkeypatch, capsys, tmp_path):
    """A finished tiny run that kept its checkpoint (so it can be resumed and extended)."""
    folder = tmp_path / "runs" / "a-house"
    assert morph(monkeypatch, "run", *TINY, "run.keep_checkpoint=true", "-o", folder) == 0
    capsys.readouterr()
    return folder


def test_resume_without_o_asks_for_the_folder_and_names_resumable_runs(monkeypatch, capsys, kept_run):
    assert morph(monkeypatch, "run", "--resume") == 1
    assert message(capsys) == ("--resume needs the run folder to continue: pass it with -o, e.g. "
                               "`morph run --resume -o runs/a-house` (resumable here: runs/a-house)")
    assert morph(monkeypatch, "run", "--resume", "-o", "runs/a-house", "-n", "3") == 0  # the advice works
    assert "resuming runs/a-house from step 2/3 (checkpoint.pt)" in capsys.readouterr().err


def test_resume_with_another_prior_names_the_swap_not_the_runs_own_keys(monkeypatch, capsys, kept_run):
    before = folder_hash(kept_run)
    assert morph(monkeypatch, "run", "--resume", "-o", kept_run, "--geom", "example") == 1
    assert message(capsys) == (f"--resume continues {kept_run} with its own plugins ({kept_run / 'config.yaml'}); "
                               f"--geom example would change geometry.name from 'tiny' to 'example', which a resumed "
                               f"run cannot change: drop --geom example, or start a new run with another -o")
    assert folder_hash(kept_run) == before
    assert morph(monkeypatch, "run", "--resume", "-o", kept_run, "-n", "3") == 0  # dropped: it resumes


def test_resume_with_an_empty_config_yaml_uses_the_checkpoints_copy(monkeypatch, capsys, kept_run):
    saved = (kept_run / "config.yaml").read_text()
    (kept_run / "config.yaml").write_text("")
    assert morph(monkeypatch, "run", "--resume", "-o", kept_run, "-n", "3") == 0
    assert "resuming" in capsys.readouterr().err
    assert (kept_run / "config.yaml").read_text().replace("iterations: 3", "iterations: 2") == saved


def test_resume_with_an_empty_config_yaml_and_no_checkpoint(monkeypatch, capsys, tmp_path):
    folder = tmp_path / "r"
    folder.mkdir()
    (folder / "config.yaml").write_text("")
    assert morph(monkeypatch, "run", "--resume", "-o", folder) == 1
    assert message(capsys) == (f"nothing to resume in {folder}: its config.yaml is empty or damaged and it has no "
                               f"checkpoint.pt (the run stopped before its first checkpoint); start it again with "
                               f"`morph run -p PROMPT -o {folder} --overwrite`")
    assert morph(monkeypatch, "run", *TINY, "-o", folder, "--overwrite") == 0  # the advice works


def test_o_an_existing_file_suggests_nothing_that_is_refused(monkeypatch, capsys, tmp_path):
    (tmp_path / "essay.txt").write_text("my essay\n")
    before = folder_hash(tmp_path)
    assert morph(monkeypatch, "run", *TINY, "-o", tmp_path / "essay.txt") == 1
    line = message(capsys)
    assert line == (f"cannot write output folder {tmp_path / 'essay.txt'}: it is a file, not a folder; check the "
                    f"path, or choose another output path (-o)")
    assert "--resume" not in line and "--overwrite" not in line
    assert morph(monkeypatch, "run", *TINY, "-o", tmp_path / "essay.txt", "--resume") == 1
    assert message(capsys) == line  # the same fault, the same words
    assert folder_hash(tmp_path) == before


def test_o_a_folder_morph_did_not_make_suggests_nothing_that_is_refused(monkeypatch, capsys, tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine\n")
    before = folder_hash(mine)
    assert morph(monkeypatch, "run", *TINY, "-o", mine) == 1
    line = message(capsys)
    assert line == (f"-o {mine} is a folder morph did not make (it holds notes.txt); morph writes only into a new "
                    f"folder or a run folder: choose another -o")
    assert morph(monkeypatch, "run", *TINY, "-o", mine, "--resume") == 1
    assert message(capsys) == (f"nothing to resume: {mine} is not a run folder (morph did not make it: no "
                               f".morph-folder, config.yaml or checkpoint.pt); check -o")
    assert folder_hash(mine) == before


def test_a_finished_run_without_checkpoint_suggests_only_overwrite(monkeypatch, capsys, tmp_path):
    folder = tmp_path / "done"
    assert morph(monkeypatch, "run", *TINY, "-o", folder) == 0
    capsys.readouterr()
    assert morph(monkeypatch, "run", *TINY, "-o", folder) == 1
    assert message(capsys) == (f"run folder {folder} holds a finished run; pass --overwrite to make it again, or "
                               f"choose another -o (it has no checkpoint.pt to resume: run.keep_checkpoint=false)")
    assert morph(monkeypatch, "run", *TINY, "-o", folder, "--overwrite") == 0  # the advice works


def test_a_wrong_type_shows_the_value_as_read(monkeypatch, capsys):
    assert morph(monkeypatch, "run", *TINY, "sds.cfg_scale=ugly: bad") == 1
    assert message(capsys) == ("config key 'sds.cfg_scale' in command-line overrides has a value of the wrong type; "
                               "the value given reads as a mapping {'ugly': 'bad'} (YAML reads `a: b` as one); it "
                               "takes a number, e.g. sds.cfg_scale=10.0")


@pytest.mark.parametrize("typed, suggested", [("torc", "torch"), ("tochr", "torch"), ("Torch", "torch"),
                                              ("tor", "torch"), ("pytorch3d", None), ("rh", None),
                                              ("nvdiffrast", None), ("opengl", None)])
def test_only_close_names_are_suggested(monkeypatch, capsys, typed, suggested):
    assert closest_match(typed, ["moderngl", "torch"]) == suggested
    assert morph(monkeypatch, "run", *TINY, "--renderer", typed) == 1
    line = message(capsys)
    assert line.startswith(f"no renderer plugin named {typed!r}; installed: ")
    assert ("Did you mean 'torch'?" in line) == (suggested == "torch")


def test_sd21_is_not_offered_sd15(monkeypatch, capsys):
    assert morph(monkeypatch, "run", *TINY, "--diffusion", "sd21") == 1
    assert "Did you mean" not in message(capsys)


def test_invalid_batch_rows_are_told_to_be_fixed_not_rerun(monkeypatch, capsys, tmp_path):
    rows = tmp_path / "rows.jsonl"
    rows.write_text('{"prompt": "a house"}\n{"prompt": "a tree", "optim.iteratons": 3}\n')
    args = ["batch", rows, "-o", tmp_path / "out", "--geom", "tiny", "--diffusion", "fake", "optim.iterations=1",
            *[a for a in TINY if "=" in a]]
    assert morph(monkeypatch, *args) == 1
    err = " ".join(capsys.readouterr().err.split())
    assert (f"1 of 2 rows are invalid ({rows}:2: ConfigError: unknown config key 'optim.iteratons'") in err
    assert f"fix it in {rows}, then run the command again (finished rows are skipped)" in err
    assert "Run the same command again" not in err
    rows.write_text('{"prompt": "a house"}\n{"prompt": "a tree", "optim.iterations": 1}\n')  # fixed
    assert morph(monkeypatch, *args) == 0
    records = [json.loads(line) for line in (tmp_path / "out" / "index.jsonl").read_text().splitlines()]
    assert records[-1]["status"] == "complete"
    assert torch.tensor([r["status"] == "complete" for r in records]).sum() >= 2


def test_a_negative_prompt_with_a_colon_is_text_not_a_type_error(monkeypatch, tmp_path):
    """Free text reaches the config literally (the typed-value message above is for typed keys only)."""
    folder = tmp_path / "r"
    assert morph(monkeypatch, "run", *TINY, "sds.negative_prompt=ugly: bad", "-o", folder) == 0
    assert json.loads((folder / "run.json").read_text())["provenance"]["negative_prompt_sent"] == "ugly: bad"


def test_resume_after_config_yaml_was_edited_names_the_edit_not_the_command_just_run(monkeypatch, capsys, kept_run):
    saved = kept_run / "config.yaml"
    saved.write_text(saved.read_text().replace("cfg_scale: 10.0", "cfg_scale: 3.0"))
    assert morph(monkeypatch, "run", "--resume", "-o", kept_run, "-n", "3") == 1
    line = message(capsys)
    assert line == (f"{saved} differs from the config {kept_run / 'checkpoint.pt'} was written with (sds.cfg_scale: "
                    f"10.0 -> 3.0); a resumed run keeps its settings: undo the edit (or delete {saved}: it is "
                    f"restored from the checkpoint), or start a new run with another -o")
    saved.unlink()  # the advice works
    assert morph(monkeypatch, "run", "--resume", "-o", kept_run, "-n", "3") == 0
