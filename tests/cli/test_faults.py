"""Ordinary faults through the real CLI: exit 1, one line naming the fix, no traceback, no user file changed."""

from __future__ import annotations


import pytest
import torch

from morph.errors import ConfigError
from morph.testing.tiny_prior import registered_tiny_prior, write_tiny_run
from tests.cli.helpers import folder_hash, morph, one_line

#: a 2-step run of the tiny prior with the weight-free diffusion prior, at a few pixels
TINY = ["--geom", "tiny", "--diffusion", "fake", "-p", "a house", "-n", "2", "--device", "cpu",
        "diffusion.num_views=4", "schedule.low_resolution=32", "schedule.high_resolution=32",
        "appearance.log2_table_size=12", "run.texture_resolution=32", "run.turntable_resolution=32",
        "run.preview_every=0"]


@pytest.fixture(autouse=True)
def _tiny_plugins_here(tiny_plugins, monkeypatch, tmp_path):
    """The tiny test plugins registered (morph's pytest plugin), in a fresh current folder."""
    monkeypatch.chdir(tmp_path)  # a run that gets past its checks writes runs/… here, not into the checkout


def error_line(capsys) -> str:
    """The error message on stderr (what follows ``error:``), checked to be the last thing and no traceback."""
    err = capsys.readouterr().err
    assert "Traceback" not in err and "error:" in err, err
    return one_line(err[err.index("error:"):])


@pytest.mark.parametrize("values, message", [
    (["-n", "0"], "optim.iterations=0 is out of range"),
    (["-n", "-5"], "optim.iterations=-5 is out of range"),
    (["camera.num_views=0"], "camera.num_views=0 is out of range"),
    (["sds.cfg_scale=-2"], "sds.cfg_scale=-2 is out of range"),
    (["run.turntable_resolution=100000"], "from 8 to 2048"),
])
def test_bad_values_are_refused_before_any_folder_is_made(monkeypatch, capsys, tmp_path, values, message):
    assert morph(monkeypatch, "run", *TINY, *values, "-o", tmp_path / "run") == 1
    err = error_line(capsys)
    assert message in err and "set it with e.g." in err
    assert not (tmp_path / "run").exists()


def test_a_type_error_shows_no_omegaconf_internals(monkeypatch, capsys):
    assert morph(monkeypatch, "run", *TINY, "run.seed=lots") == 1
    err = error_line(capsys)
    assert "it takes an integer, e.g. run.seed=0" in err
    assert "full_key" not in err and "object_type" not in err and "reference_type" not in err


def test_debug_keeps_the_traceback(monkeypatch):
    with pytest.raises(ConfigError, match="out of range"):
        morph(monkeypatch, "--debug", "run", *TINY, "-n", "0")


def test_extends_never_prints_a_files_contents(monkeypatch, capsys, tmp_path):
    (tmp_path / "secret.txt").write_text("password: hunter2\napi_token: abc123\n")
    (tmp_path / "config.yaml").write_text("extends: secret.txt\n")
    assert morph(monkeypatch, "run", *TINY, "--config", tmp_path / "config.yaml") == 1
    err = error_line(capsys)
    assert "is not a morph config" in err and "hunter2" not in err and "abc123" not in err


def test_a_binary_prompts_file_is_one_line(monkeypatch, capsys, tmp_path):
    (tmp_path / "prompts.txt").write_bytes(bytes(range(256)) * 4)
    assert morph(monkeypatch, "batch", tmp_path / "prompts.txt", "-o", tmp_path / "out") == 1
    assert "is not UTF-8 text" in error_line(capsys)
    assert not (tmp_path / "out").exists()


@pytest.fixture
def finished(tmp_path):
    with registered_tiny_prior():
        yield write_tiny_run(tmp_path / "a", torch.tensor([0.5, -0.3, 0.2, 0.1]))


def test_render_into_an_existing_folder_names_the_fix(monkeypatch, capsys, tmp_path, finished):
    (tmp_path / "pictures").mkdir()
    (tmp_path / "pictures" / "holiday.png").write_bytes(b"mine")
    before = folder_hash(tmp_path / "pictures")
    assert morph(monkeypatch, "render", finished, "-o", tmp_path / "pictures", "--size", "16") == 1
    assert "is a folder; name the PNG to write, e.g. -o" in error_line(capsys)
    assert folder_hash(tmp_path / "pictures") == before


def test_render_size_is_capped_before_anything_renders(monkeypatch, capsys, tmp_path, finished):
    before = folder_hash(finished)
    assert morph(monkeypatch, "render", finished, "--size", "100000") == 1
    assert "--size 100000 is out of range: use 8 to 2048" in error_line(capsys)
    assert folder_hash(finished) == before


def test_a_changed_file_is_caught_by_its_hash(monkeypatch, capsys, tmp_path, finished):
    from morph.run.folder import is_complete

    path = finished / "coefficients.json"
    text = path.read_text()
    path.write_text(text.replace("0.5", "0.4", 1))  # same size, other content
    assert not is_complete(finished)
    assert morph(monkeypatch, "edit", finished, "--set", "pc1=1", "-o", tmp_path / "e") == 1
    assert "coefficients.json has changed (its SHA-256 differs" in error_line(capsys)
    assert not (tmp_path / "e").exists()


def test_rich_markup_in_paths_and_prompts_prints_literally(monkeypatch, capsys, tmp_path):
    folder = tmp_path / "[/]odd [bold]name"
    assert morph(monkeypatch, "run", *TINY, "-p", "a [/] house [red]", "-o", folder) == 0
    out = capsys.readouterr()
    assert str(folder) in one_line(out.out) and "a [/] house [red]" in out.err
    assert morph(monkeypatch, "render", tmp_path / "[/]missing") == 1
    assert "[/]missing" in error_line(capsys)


def test_an_os_error_is_one_line_with_the_path_and_the_fix(monkeypatch, capsys, tmp_path):
    (tmp_path / "a-file").write_text("not a folder")
    assert morph(monkeypatch, "run", *TINY, "-o", tmp_path / "a-file" / "run") == 1
    err = error_line(capsys)
    assert str(tmp_path / "a-file") in err and "check the path" in err
    assert (tmp_path / "a-file").read_text() == "not a folder"


def test_a_run_shorter_than_the_preview_interval_gets_one_preview(monkeypatch, tmp_path):
    folder = tmp_path / "run"
    args = [a for a in TINY if a != "run.preview_every=0"]
    assert morph(monkeypatch, "run", *args, "run.preview_every=250", "run.preview_resolution=16", "-o", folder) == 0
    assert sorted(p.name for p in (folder / "preview").iterdir()) == ["step_000002.png"]
