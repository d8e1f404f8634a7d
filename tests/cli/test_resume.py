"""``morph run --resume -o DIR`` resumes exactly as the Ctrl-C message prints it, and refuses what it cannot."""

from __future__ import annotations

import pytest

from morph.hooks import get_plugin_manager, hookimpl
from tests.cli.helpers import folder_hash, morph, one_line

#: a run of the tiny prior and the weight-free diffusion prior: not the default plugins
TINY = ["--geom", "tiny", "--diffusion", "fake", "-p", "a house", "-n", "3", "--device", "cpu",
        "diffusion.num_views=4", "schedule.low_resolution=32", "schedule.high_resolution=32",
        "appearance.log2_table_size=12", "run.texture_resolution=32", "run.turntable_resolution=32",
        "run.preview_every=0", "run.checkpoint_every=1"]


@pytest.fixture(autouse=True)
def _with_tiny_plugins(tiny_plugins):  # every test here runs the tiny plugins (morph's pytest plugin)
    yield


class _CtrlCAtStep1:
    @hookimpl
    def morph_on_step(self, step, record):
        if step == 1:
            raise KeyboardInterrupt


@pytest.fixture
def interrupted(monkeypatch, capsys, tmp_path):
    """A run folder interrupted after 2 of 3 steps; yields (folder, what the Ctrl-C message printed)."""
    plugin = _CtrlCAtStep1()
    get_plugin_manager().register(plugin)
    try:
        assert morph(monkeypatch, "run", *TINY, "-o", tmp_path / "run") == 130
    finally:
        get_plugin_manager().unregister(plugin)
    return tmp_path / "run", one_line(capsys.readouterr().err)


def test_resume_as_printed_uses_the_runs_own_config(monkeypatch, capsys, interrupted):
    folder, message = interrupted
    printed = message.split("Continue with: ")[1].split()[:5]
    assert printed == ["morph", "run", "--resume", "-o", str(folder)]
    assert morph(monkeypatch, *printed[1:]) == 0
    assert len((folder / "log.jsonl").read_text().splitlines()) == 3 and (folder / "run.json").is_file()


def test_resume_refuses_a_changed_setting_before_touching_the_folder(monkeypatch, capsys, interrupted):
    folder, _ = interrupted
    before = folder_hash(folder)
    assert morph(monkeypatch, "run", "--resume", "-o", folder, "-p", "a castle") == 1
    err = one_line(capsys.readouterr().err)
    assert "run.prompt: 'a house' -> 'a castle'" in err and "Only optim.iterations" in err
    assert "Traceback" not in err and folder_hash(folder) == before
    assert morph(monkeypatch, "run", "--resume", "-o", folder, "-n", "4") == 0  # resumable: extend the run
    assert len((folder / "log.jsonl").read_text().splitlines()) == 4


def test_resume_of_a_folder_that_does_not_exist_refuses(monkeypatch, capsys, tmp_path):
    assert morph(monkeypatch, "run", *TINY, "--resume", "-o", tmp_path / "nope") == 1
    err = one_line(capsys.readouterr().err)
    assert "nothing to resume" in err and "drop --resume" in err
    assert not (tmp_path / "nope").exists()


def test_the_engine_refuses_to_resume_a_missing_folder(tmp_path):
    from morph.run import resolve_config
    from morph.errors import CheckpointError
    from morph.run.engine import run

    config = resolve_config(overrides=["geometry.name=tiny", "diffusion.name=fake", "run.prompt=x",
                                       f"run.output={tmp_path / 'nope'}"])
    with pytest.raises(CheckpointError, match="nothing to resume"):
        run(config, resume=True, progress=False)
    assert not (tmp_path / "nope").exists()


def test_inside_a_batch_the_ctrl_c_hint_names_morph_batch(monkeypatch, capsys, tmp_path):
    (tmp_path / "prompts.txt").write_text("a house\n")
    plugin = _CtrlCAtStep1()
    get_plugin_manager().register(plugin)
    try:
        code = morph(monkeypatch, "batch", tmp_path / "prompts.txt", "-o", tmp_path / "out", "geometry.name=tiny",
                     "diffusion.name=fake", *[item for item in TINY[8:] if "=" in item], "optim.iterations=3",
                     "run.device=cpu")
    finally:
        get_plugin_manager().unregister(plugin)
    err = one_line(capsys.readouterr().err)
    assert code == 130
    assert "the same `morph batch` command again" in err and "morph run --resume" not in err
