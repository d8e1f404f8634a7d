"""``--overwrite`` deletes only what morph wrote: one rule (``morph.owned_folder``) for every command."""

from __future__ import annotations

import json

import pytest
import torch

from morph.errors import OutputExistsError
from morph.owned_folder import MARKER_NAME, FolderKind, check_replaceable, replace_folder
from morph.run.engine import run
from morph.run.folder import RUN_FOLDER, is_complete, load_run
from morph.testing.tiny_prior import registered_tiny_prior, write_tiny_run
from tests.cli.helpers import folder_hash, morph, one_line


def test_run_overwrite_keeps_a_users_file_in_a_subfolder(tmp_path, tiny_config):
    folder = tmp_path / "run"
    run(tiny_config(folder), progress=False)
    (folder / "textures" / "my_hand_painted.png").write_bytes(b"the user's painting")
    before = folder_hash(folder)
    with pytest.raises(OutputExistsError, match="textures/my_hand_painted.png"):
        run(tiny_config(folder), overwrite=True, progress=False)
    assert folder_hash(folder) == before


def test_run_overwrite_replaces_its_own_folder_and_half_written_runs(tmp_path, tiny_config):
    folder = tmp_path / "run"
    run(tiny_config(folder), progress=False)
    assert json.loads((folder / MARKER_NAME).read_text())["kind"] == "run"
    (folder / "run.json").unlink()  # as if killed while writing the outputs
    run(tiny_config(folder), overwrite=True, progress=False)
    assert is_complete(folder)


def test_run_overwrite_refuses_a_folder_morph_did_not_make(tmp_path, tiny_config):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "mesh.obj").write_text("# my own sculpt\n")
    before = folder_hash(folder)
    with pytest.raises(OutputExistsError, match="no .morph-folder marker.*mesh.obj"):
        run(tiny_config(folder), overwrite=True, progress=False)
    assert folder_hash(folder) == before


def test_an_unmarked_run_folder_of_an_earlier_morph_is_replaced_when_it_holds_only_run_files(tmp_path, tiny_config):
    folder = tmp_path / "old"
    run(tiny_config(folder), progress=False)
    (folder / MARKER_NAME).unlink()
    check_replaceable(folder, RUN_FOLDER)
    (folder / "notes.txt").write_text("mine")
    with pytest.raises(OutputExistsError, match="notes.txt"):
        check_replaceable(folder, RUN_FOLDER)


@pytest.mark.parametrize("command", ["edit", "swap-texture"])
def test_edit_and_swap_texture_overwrite_keep_a_users_notes(monkeypatch, capsys, tmp_path, command):
    with registered_tiny_prior():
        source = write_tiny_run(tmp_path / "a", torch.tensor([0.5, -0.3, 0.2, 0.1]))
        out = tmp_path / "out"
        args = ["--set", "pc1=1"] if command == "edit" else [str(source)]
        assert morph(monkeypatch, command, source, *args, "-o", out) == 0
        assert (out / "turntable.png").is_file() and load_run(out)  # complete, hashes match
        (out / "notes.txt").write_text("do not lose me")
        before = folder_hash(out)
        capsys.readouterr()
        assert morph(monkeypatch, command, source, *args, "-o", out, "--overwrite") == 1
        err = one_line(capsys.readouterr().err)
        assert "notes.txt" in err and "Traceback" not in err and "choose another output folder" in err
        assert folder_hash(out) == before
        (out / "notes.txt").unlink()
        assert morph(monkeypatch, command, source, *args, "-o", out, "--overwrite") == 0


def test_replace_folder_refuses_another_kind_and_the_root(tmp_path):
    kind = FolderKind("tiny-models", ("manifest.json",))
    with replace_folder(tmp_path / "t", kind) as tmp:
        (tmp / "manifest.json").write_text("{}")
    with pytest.raises(OutputExistsError, match="'tiny-models' folder, not a run folder"):
        check_replaceable(tmp_path / "t", RUN_FOLDER)
    with pytest.raises(OutputExistsError, match="root"):
        check_replaceable("/", kind)
