"""A full disk while writing: one line that says how much is needed and how to go on; nothing else changes.

The real cases run on a small tmpfs (mounting one needs root: skipped otherwise), so the disk
fills as it would, with each writer's own error (torch's zip writer, safetensors, Python's
``write``). The injected case raises ``OSError(ENOSPC)`` from the file object torch writes
through, on any machine.
"""

from __future__ import annotations

import errno
import json
import re
import subprocess

import pytest
import torch

from morph.run.checkpoint import load_checkpoint
from tests.cli.helpers import folder_hash, morph, one_line
from tests.cli.test_faults import TINY, error_line

FULL = re.compile(r"the disk is full: writing (\S+) needs about ([\d.]+ [kMG]B) and ([\d.]+ [kMG]B) are free; (.*)$")
UNITS = {"kB": 1e3, "MB": 1e6, "GB": 1e9}


def megabytes(amount: str) -> float:
    number, unit = amount.split()
    return float(number) * UNITS[unit] / 1e6


@pytest.fixture(autouse=True)
def _tiny_plugins_here(tiny_plugins, monkeypatch, tmp_path):
    """The tiny test plugins registered (morph's pytest plugin), in a fresh current folder."""
    monkeypatch.chdir(tmp_path)


@pytest.fixture
def small_disk(tmp_path):
    """``mount(size)`` -> a folder on a tmpfs of that size, with a user's file on it; ``grow(size)`` resizes it."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = []

    class Disk:
        path = disk

        @staticmethod
        def mount(size: str):
            done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(disk)],
                                  capture_output=True, text=True)
            if done.returncode != 0:
                pytest.skip(f"cannot mount a tmpfs here (needs root): {done.stderr.strip()}")
            mounted.append(disk)
            (disk / "notes.txt").write_text("a user's file on the same disk\n")
            return disk

        @staticmethod
        def grow(size: str):
            subprocess.run(["mount", "-o", f"remount,size={size}", str(disk)], check=True)

    yield Disk
    if mounted:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def full_disk_line(capsys, small: bool = True) -> tuple[str, float, float, str]:
    line = error_line(capsys)
    match = FULL.search(line)
    assert match, line
    path, needed, free, fix = match.groups()
    assert megabytes(needed) > megabytes(free) or not small  # on the small disk: it does not fit
    return path, megabytes(needed), megabytes(free), fix


def test_a_full_disk_while_writing_field_pt_resumes_once_there_is_room(monkeypatch, capsys, small_disk):
    disk = small_disk.mount("1m")  # the checkpoint (0.6 MB) fits, field.pt (0.5 MB more) does not
    folder = disk / "run"
    notes = folder_hash(disk)
    assert morph(monkeypatch, "run", *TINY, "-o", folder) == 1
    path, needed, free, fix = full_disk_line(capsys)
    assert path == str(folder / "field.pt") and 0.5 <= needed <= 0.7
    assert fix == f"free some space, then continue the run with `morph run --resume -o {folder}` " \
                  f"(its last checkpoint is intact)"
    assert not (folder / "run.json").exists() and not list(folder.glob(".tmp-*"))
    assert folder_hash(disk)["notes.txt"] == notes["notes.txt"]
    small_disk.grow("4m")
    assert morph(monkeypatch, "run", "--resume", "-o", folder) == 0  # the advice works
    assert "resuming" in capsys.readouterr().err
    assert json.loads((folder / "run.json").read_text())["status"] == "complete"


def test_a_full_disk_while_checkpointing_keeps_the_last_checkpoint(monkeypatch, capsys, small_disk):
    disk = small_disk.mount("1m")  # one checkpoint fits, the second one's temporary file does not
    folder = disk / "run"
    assert morph(monkeypatch, "run", *TINY, "-n", "3", "run.checkpoint_every=1", "-o", folder) == 1
    path, needed, free, fix = full_disk_line(capsys)
    assert path == str(folder / "checkpoint.pt")
    assert fix.startswith(f"free some space, then continue the run with `morph run --resume -o {folder}`")
    assert load_checkpoint(folder).step == 1
    small_disk.grow("4m")
    assert morph(monkeypatch, "run", "--resume", "-o", folder) == 0
    assert "resuming" in one_line(capsys.readouterr().err)
    assert json.loads((folder / "run.json").read_text())["status"] == "complete"


def test_a_full_disk_before_the_first_checkpoint_says_start_again(monkeypatch, capsys, small_disk):
    disk = small_disk.mount("512k")
    folder = disk / "run"
    assert morph(monkeypatch, "run", *TINY, "-o", folder) == 1
    path, _, _, fix = full_disk_line(capsys)
    assert path == str(folder / "checkpoint.pt") and fix == "free some space, then start the run again with --overwrite"
    small_disk.grow("4m")
    assert morph(monkeypatch, "run", *TINY, "-o", folder, "--overwrite") == 0


def test_a_full_disk_while_writing_tiny_models_leaves_nothing(monkeypatch, capsys, small_disk):
    disk = small_disk.mount("4m")
    before = folder_hash(disk)
    assert morph(monkeypatch, "dev", "tiny-models", disk / "tiny", "--no-extras") == 1
    path, needed, free, fix = full_disk_line(capsys)
    assert path == str(disk / "tiny") and needed == pytest.approx(17.4)
    assert fix == "free some space there, or choose a folder on another disk"
    assert folder_hash(disk) == before and sorted(p.name for p in disk.iterdir()) == ["notes.txt"]


def test_enospc_from_the_file_torch_writes_through_is_a_full_disk(monkeypatch, capsys, tmp_path):
    """Any machine: the second torch.save (the step-2 checkpoint) finds the disk full."""
    real_save, saves = torch.save, []

    def fill_the_disk(obj, handle, *args, **kwargs):
        saves.append(handle)
        if len(saves) == 2:
            handle.write(b"PK\x03\x04 partial")
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_save(obj, handle, *args, **kwargs)

    monkeypatch.setattr(torch, "save", fill_the_disk)
    folder = tmp_path / "run"
    assert morph(monkeypatch, "run", *TINY, "-n", "3", "run.checkpoint_every=1", "-o", folder) == 1
    path, _, _, fix = full_disk_line(capsys, small=False)
    assert path == str(folder / "checkpoint.pt") and f"morph run --resume -o {folder}" in fix
    assert load_checkpoint(folder).step == 1 and not list(folder.glob(".tmp-*"))
    monkeypatch.setattr(torch, "save", real_save)
    assert morph(monkeypatch, "run", "--resume", "-o", folder) == 0
    assert json.loads((folder / "run.json").read_text())["status"] == "complete"


def test_a_full_disk_while_saving_a_prior_file(small_disk):
    """safetensors removes its partial file before raising: the free space left is what gives it away."""
    import shutil

    from morph.errors import DiskFullError
    from morph.prior import save_prior
    from morph.testing.tiny_prior import make_tiny_linear_model

    disk = small_disk.mount("64k")
    free = shutil.disk_usage(disk).free
    (disk / "ballast").write_bytes(b"\0" * (free - 4096))  # one page left: the file needs two
    before = folder_hash(disk)
    with pytest.raises(DiskFullError, match=rf"^the disk is full: writing {disk}/tiny.safetensors needs about "
                                            rf"\d+ kB and 4 kB are free; free some space there"):
        save_prior(disk / "tiny.safetensors", make_tiny_linear_model())
    assert folder_hash(disk) == before


def test_enospc_while_writing_tiny_models_is_one_line_and_leaves_nothing(monkeypatch, capsys, tmp_path):
    """Any machine: the last file of the folder (manifest.json) finds the disk full."""
    from pathlib import Path

    real_write_text = Path.write_text

    def fill_the_disk(self, *args, **kwargs):
        if self.name == "manifest.json":
            raise OSError(errno.ENOSPC, "No space left on device", str(self))
        return real_write_text(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", fill_the_disk)
    (tmp_path / "notes.txt").write_text("mine\n")
    before = folder_hash(tmp_path)
    assert morph(monkeypatch, "dev", "tiny-models", tmp_path / "tiny", "--no-extras") == 1
    path, needed, _, fix = full_disk_line(capsys, small=False)
    assert path == str(tmp_path / "tiny") and needed == pytest.approx(17.4)
    assert fix == "free some space there, or choose a folder on another disk"
    assert folder_hash(tmp_path) == before and sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]
