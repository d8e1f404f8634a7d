"""Quiet, readable output: at 80 columns nothing is cut with "…" and every fix command appears whole;
a prompt longer than the text encoder reads is one morph line, not a Python warning per call; logs
written to files carry no ANSI codes; doctor's CUDA advice is the getting-started page's."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from morph.doctor import cuda_install_command
from morph.registry import register_plugin, unregister_plugin
from morph.testing.tiny_prior import TinyPrior
from tests.cli.helpers import morph

ROOT = Path(__file__).resolve().parents[2]
ANSI = re.compile(r"\x1b\[")


def morph_at_80_columns(*args: str, **kwargs) -> subprocess.CompletedProcess:
    env = {**os.environ, "COLUMNS": "80", "TERM": "xterm"}
    return subprocess.run([sys.executable, "-m", "morph_cli", *args], capture_output=True, text=True, env=env,
                          timeout=300, **kwargs)


def assert_nothing_cut(text: str) -> None:
    cut = [line for line in text.splitlines() if line.rstrip().endswith("…")]
    assert not cut, cut


@pytest.mark.slow  # a subprocess or tiny models: 7-17 s on 2 shared cores
def test_doctor_at_80_columns_prints_every_fix_whole():
    checks = json.loads(morph_at_80_columns("doctor", "--json").stdout)
    shown = morph_at_80_columns("doctor")
    assert shown.returncode == 0, shown.stderr
    assert_nothing_cut(shown.stdout)
    fixes = [check["fix"] for check in checks if check["fix"]]
    assert fixes and all(f"fix: {fix}" in shown.stdout for fix in fixes)
    for check in checks:  # every check is there, its detail wrapped at most
        assert check["name"] in shown.stdout
        assert " ".join(check["detail"].split()) in " ".join(shown.stdout.split())


@pytest.mark.slow  # a subprocess or tiny models: 7-17 s on 2 shared cores
def test_doctors_cuda_advice_is_the_readme_install_command():
    import torch

    if torch.cuda.is_available() or torch.version.cuda:
        pytest.skip("this machine's torch has CUDA: doctor gives no install advice")
    checks = {check["name"]: check for check in json.loads(morph_at_80_columns("doctor", "--json").stdout)}
    command = cuda_install_command(torch.__version__)
    assert checks["CUDA"]["fix"].endswith(command)
    page = (ROOT / "docs" / "getting-started.md").read_text()
    install = page[page.index("## Install"):page.index("## On a GPU")]
    assert command in install
    pin = re.search(r"^torch==(\S+)$", (ROOT / "requirements.txt").read_text(), re.M).group(1)
    assert command.endswith(f"torch=={pin}")


@pytest.mark.slow  # a subprocess or tiny models: 7-17 s on 2 shared cores
def test_list_plugins_at_80_columns_names_everything_whole():
    infos = json.loads(morph_at_80_columns("list-plugins", "--json").stdout)
    shown = morph_at_80_columns("list-plugins", "--check")
    assert shown.returncode == 0, shown.stderr
    assert_nothing_cut(shown.stdout)
    for info in infos:
        assert re.search(rf"\b{re.escape(info['name'])}\b", shown.stdout)
        assert info["distribution"] in shown.stdout


@pytest.mark.slow  # a subprocess or tiny models: 7-17 s on 2 shared cores
def test_tiny_models_at_80_columns_prints_each_setting_whole(tmp_path):
    folder = tmp_path / "a folder with a long name so that settings are wider than eighty columns"
    shown = morph_at_80_columns("dev", "tiny-models", str(folder), "--no-extras")
    assert shown.returncode == 0, shown.stderr
    assert_nothing_cut(shown.stdout)
    lines = shown.stdout.splitlines()
    prose = [line for line in lines if not line.startswith("    ")]
    assert all(len(line) <= 80 for line in prose), prose
    assert "RANDOM weights" in shown.stdout
    manifest = json.loads((folder / "manifest.json").read_text())
    for values in manifest.values():
        for key, value in values.items():
            item = f"diffusion.{key}={value if isinstance(value, str) else json.dumps(value)}"
            assert f"    '{item}'" in lines  # one whole, shell-quoted word per line (the path has spaces)


@pytest.fixture
def tiny_geometry():
    register_plugin("geometry", TinyPrior)
    yield
    unregister_plugin("geometry", TinyPrior.name)


@pytest.mark.slow  # a subprocess or tiny models: 7-17 s on 2 shared cores
def test_a_long_prompt_is_one_morph_line_per_text_and_no_warning(monkeypatch, capsys, tmp_path, tiny_geometry):
    from morph_diffusion.tiny import write_tiny_models
    from transformers import CLIPTokenizer

    models = write_tiny_models(tmp_path / "tiny")
    prompt = "a very detailed old sea captain " * 4
    tokenizer = CLIPTokenizer.from_pretrained(models.sd15 / "tokenizer")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert morph(monkeypatch, "run", "--geom", "tiny", "--diffusion", "sd15", "--diffusion-path", models.sd15,
                     "-p", prompt, "-n", "1", "--device", "cpu", "schedule.low_resolution=32",
                     "schedule.high_resolution=32", "appearance.log2_table_size=12", "run.texture_resolution=32",
                     "run.turntable_resolution=32", "run.preview_every=0", "-o", tmp_path / "run") == 0
    assert not [w for w in caught if "token" in str(w.message)], [str(w.message) for w in caught]
    err = capsys.readouterr().err
    assert "Warning" not in err
    notes = [line for line in err.splitlines() if line.startswith("note:")]
    encoder = "the sd15 text encoder (CLIPTokenizer, model_max_length 77)"
    sent = json.loads((tmp_path / "run" / "run.json").read_text())["provenance"]
    counts = [len(tokenizer(sent[key], verbose=False).input_ids) for key in ("prompt_sent", "negative_prompt_sent")]
    assert notes == [
        f"note: the prompt sent is {counts[0]} tokens long; {encoder} reads only the first 77, so the rest of it is "
        f"ignored: shorten --prompt (or run.prompt_template)",
        f"note: the negative prompt is {counts[1]} tokens long; {encoder} reads only the first 77, so the rest of it "
        f"is ignored: shorten it with sds.negative_prompt='…'"]
    assert sent["prompts_cut"] == [note.removeprefix("note: ") for note in notes]  # batch rows keep it too


@pytest.mark.slow
def test_a_ray_batch_logged_to_a_file_has_no_ansi_codes_and_no_raw_warnings(tmp_path):
    """The worker's lines used to arrive as a coloured "(BatchWorker pid=…)" Python warning per row."""
    from morph_diffusion.tiny import write_tiny_models

    models = write_tiny_models(tmp_path / "tiny")
    prompts = tmp_path / "prompts.txt"
    prompts.write_text("a very detailed old sea captain with a long grey beard, a blue hat and a pipe\n")
    log = tmp_path / "batch.log"
    settings = ["geometry.rings=4", "geometry.segments=6", "optim.iterations=1", "schedule.low_resolution=16",
                "schedule.high_resolution=32", "schedule.low_resolution_steps=1", "camera.num_views=1",
                "appearance.levels=2", "appearance.log2_table_size=8", "run.texture_resolution=16",
                "run.turntable_resolution=32", "run.preview_every=0", "run.device=cpu"]
    env = {key: value for key, value in os.environ.items() if key != "RAY_COLOR_PREFIX"}
    with open(log, "w") as handle:
        done = subprocess.run([sys.executable, "-m", "morph_cli", "batch", str(prompts), "-o", str(tmp_path / "out"),
                               "--ray", "local", "--geom", "example", "--diffusion", "sd15", "--diffusion-path",
                               str(models.sd15), *settings], stdout=handle, stderr=subprocess.STDOUT, env=env,
                              timeout=600)
    text = log.read_text()
    assert done.returncode == 0, text
    assert not ANSI.search(text), [line for line in text.splitlines() if ANSI.search(line)]
    assert "UserWarning" not in text and "tokens" not in text


def test_the_run_progress_bar_keeps_its_numbers_at_80_columns(monkeypatch, capsys, tmp_path, tiny_geometry):
    from morph.testing.fakes import FakeDiffusionPrior

    from tests.cli.test_faults import TINY

    monkeypatch.setenv("COLUMNS", "80")
    register_plugin("diffusion", FakeDiffusionPrior)
    try:
        args = [a for a in TINY if a not in ("-p", "a house")]
        assert morph(monkeypatch, "run", *args, "-p", "a very detailed old sea captain", "-o", tmp_path / "r") == 0
    finally:
        unregister_plugin("diffusion", FakeDiffusionPrior.name)
    (bar,) = [line for line in capsys.readouterr().err.splitlines() if "ETA" in line]
    assert re.search(r"2/2 loss \S+ skipped 0 \d:\d\d:\d\d ETA \d:\d\d:\d\d", bar), bar
    assert bar.startswith("a very detailed… ") and len(bar.rstrip()) <= 80
