"""``morph metric export-clip SRC DIR --overwrite`` replaces only a folder it wrote, holding only its files."""

from __future__ import annotations

from morph_cli.testing import folder_hash, morph, one_line


def test_export_clip_overwrite_keeps_a_users_notes(monkeypatch, capsys, tiny_clip_source, exported_copy):
    (exported_copy / "notes.txt").write_text("do not lose me")
    before = folder_hash(exported_copy)
    assert morph(monkeypatch, "metric", "export-clip", tiny_clip_source, exported_copy, "--overwrite") == 1
    err = one_line(capsys.readouterr().err)
    assert "notes.txt" in err and "choose another output folder" in err and "Traceback" not in err
    assert folder_hash(exported_copy) == before


def test_export_clip_refuses_a_folder_it_did_not_write(monkeypatch, capsys, tiny_clip_source, tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "clip.json.bak").write_text("{}")
    before = folder_hash(tmp_path / "mine")
    assert morph(monkeypatch, "metric", "export-clip", tiny_clip_source, tmp_path / "mine", "--overwrite") == 1
    assert "clip.json.bak" in one_line(capsys.readouterr().err)
    assert folder_hash(tmp_path / "mine") == before
