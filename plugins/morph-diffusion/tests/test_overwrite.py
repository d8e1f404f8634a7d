"""``morph dev tiny-models DIR --overwrite`` replaces only a folder it wrote, holding only its files."""

from __future__ import annotations

import shutil

from morph_cli.testing import folder_hash, morph, one_line


def test_tiny_models_overwrite_keeps_a_users_notes(monkeypatch, capsys, tmp_path, tiny_models):
    folder = shutil.copytree(tiny_models.root, tmp_path / "tiny")
    (folder / "notes.txt").write_text("do not lose me")
    before = folder_hash(folder)
    assert morph(monkeypatch, "dev", "tiny-models", folder, "--overwrite") == 1
    err = one_line(capsys.readouterr().err)
    assert "notes.txt" in err and "choose another output folder" in err and "Traceback" not in err
    assert folder_hash(folder) == before


def test_tiny_models_overwrite_replaces_its_own_folder(monkeypatch, tmp_path, tiny_models):
    folder = shutil.copytree(tiny_models.root, tmp_path / "tiny")
    before = folder_hash(folder)
    assert morph(monkeypatch, "dev", "tiny-models", folder, "--overwrite", "--no-extras") == 0  # as the fixture
    after = folder_hash(folder)
    assert after.keys() == before.keys() and after["manifest.json"] != before["manifest.json"]  # new paths


def test_tiny_models_into_the_root_is_one_clear_line(monkeypatch, capsys):
    for extra in ([], ["--overwrite"]):
        assert morph(monkeypatch, "dev", "tiny-models", "/", *extra) == 1
        err = capsys.readouterr().err
        assert "Traceback" not in err and len(err.strip().splitlines()) <= 2 and "choose" in err
