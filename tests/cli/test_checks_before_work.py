"""Mistakes in `morph eval` and `morph score` options found before any mesh is read, model loaded or run
started: the `--up` axis, and a prompt row whose configuration does not resolve."""

from __future__ import annotations

import trimesh

from morph.batch.prompts import slugify
from tests.batch.helpers import TINY_OVERRIDES

from .helpers import morph, one_line


def _baseline(folder, prompts):
    folder.mkdir()
    for prompt in prompts:
        trimesh.creation.box().export(folder / f"{slugify(prompt)}.obj")
    return folder


def test_eval_refuses_an_unknown_up_axis_before_any_run(monkeypatch, capsys, tmp_path):
    prompts = tmp_path / "prompts.txt"
    prompts.write_text("a knight\n")
    code = morph(monkeypatch, "eval", "-o", tmp_path / "eval", "--prompts", prompts, "--up", "x",
                 "--baseline", f"boxes={_baseline(tmp_path / 'boxes', ['a knight'])}", *TINY_OVERRIDES)
    err = one_line(capsys.readouterr().err)
    assert code == 1 and "--up 'x' is not an up axis; pass one of y (glTF, most OBJ), z" in err
    assert not (tmp_path / "eval").exists()


def test_score_refuses_an_unknown_up_axis_before_reading_a_mesh(monkeypatch, capsys, tmp_path):
    mesh = tmp_path / "box.obj"
    trimesh.creation.box().export(mesh)
    assert morph(monkeypatch, "score", mesh, "-p", "a box", "--up", "x") == 1
    assert "--up 'x' is not an up axis" in one_line(capsys.readouterr().err)


def test_eval_names_a_rows_bad_key_before_the_first_run(monkeypatch, capsys, tmp_path):
    prompts = tmp_path / "prompts.csv"
    prompts.write_text("prompt,optim.nosuch\na knight,3\nan old cat,\n")
    code = morph(monkeypatch, "eval", "-o", tmp_path / "eval", "--prompts", prompts,
                 "--baseline", f"boxes={_baseline(tmp_path / 'boxes', ['a knight', 'an old cat'])}",
                 *TINY_OVERRIDES)
    err = one_line(capsys.readouterr().err)
    assert code == 1 and f"{prompts}:2: unknown config key 'optim.nosuch'" in err and "nothing was run" in err
    assert not (tmp_path / "eval" / "runs").exists()
