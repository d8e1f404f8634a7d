"""``morph check-plugin --set``: plugin settings reach the suite, and skips for missing weights are counted."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest


def _morph(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, HF_HUB_OFFLINE="1")
    return subprocess.run([sys.executable, "-m", "morph_cli", *args], capture_output=True, text=True, env=env,
                          cwd=cwd)


def _folder_hash(folder: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        digest.update(str(path.relative_to(folder)).encode() + path.read_bytes())
    return digest.hexdigest()


@pytest.mark.slow
def test_set_points_a_diffusion_suite_at_its_weights_and_missing_weights_are_counted(tmp_path):
    from morph_diffusion.tiny import write_tiny_models

    sd15 = write_tiny_models(tmp_path / "tiny").sd15
    before = _folder_hash(sd15)

    without = _morph("check-plugin", "diffusion:sd15", cwd=tmp_path)  # default: a Hub id, not in the cache
    assert without.returncode == 0, without.stdout + without.stderr
    message = " ".join(without.stderr.split())
    skipped = int(message.split(" of ")[0].split()[-1])
    assert skipped > 5 and "tests skipped for missing weights" in message
    assert "--set diffusion.KEY=VALUE" in message and "Traceback" not in without.stderr

    with_weights = _morph("check-plugin", "diffusion:sd15", "--set", f"diffusion.model={sd15}",
                          "--set", "diffusion.device=cpu", cwd=tmp_path)
    assert with_weights.returncode == 0, with_weights.stdout + with_weights.stderr
    assert " ".join(with_weights.stderr.split()).startswith("0 of ")
    assert "0 of" in with_weights.stderr and "skipped for missing weights" in with_weights.stderr
    passed = int(with_weights.stdout.split(" passed")[0].split()[-1])
    assert passed >= skipped  # the tests that were skipped now ran
    assert _folder_hash(sd15) == before


@pytest.mark.parametrize("setting, expected", [
    ("diffusion.modle=x", "has no setting 'modle'; did you mean diffusion.model?"),
    ("geometry.path=x", "is not diffusion.KEY=VALUE"),
    ("diffusion.gradient_checkpointing=maybe", "'maybe' is not a valid bool"),
])
def test_a_bad_setting_is_one_line_naming_it_before_any_test_runs(monkeypatch, capsys, setting, expected):
    from morph_cli.app import main

    monkeypatch.setattr(sys, "argv", ["morph", "check-plugin", "diffusion:sd15", "--set", setting])
    with pytest.raises(SystemExit) as exit_info:
        main()  # in this process: the setting is refused before pytest would start
    captured = capsys.readouterr()
    message = " ".join(captured.err.split())
    assert exit_info.value.code == 1 and expected in message and setting in message
    assert "Traceback" not in captured.err and "full_key" not in message and "passed" not in captured.out
