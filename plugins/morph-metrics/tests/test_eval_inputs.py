"""What `morph eval` reads: the priors' default prompt sets and the baseline folders' naming rule."""

from __future__ import annotations

from pathlib import Path

import pytest

from morph.batch.prompts import read_prompts
from morph.errors import EvaluationError
from morph.scoring.baselines import Baseline, find_baseline_meshes, missing_message, parse_baseline
from morph.scoring.evaluate import default_prompt_set

THESIS_PROMPT = "A young Peruvian soccer player with an athletic build"


def test_the_body_prior_ships_a_humanoid_set_with_the_thesis_prompt_and_seeds():
    rows = read_prompts(default_prompt_set("body"))
    assert len(rows) >= 6
    assert rows[0].prompt == THESIS_PROMPT
    assert all(row.overrides == {"run.seed": "0"} for row in rows)
    assert len({row.name for row in rows}) == len(rows)


def test_the_ictface_prior_ships_a_face_set():
    rows = read_prompts(default_prompt_set("ictface"))
    assert len(rows) >= 6 and all(row.overrides == {"run.seed": "0"} for row in rows)


def test_a_prior_without_a_set_asks_for_a_prompts_file():
    with pytest.raises(EvaluationError, match=r"geometry 'example' ships no evaluation prompt set; pass a prompts file"):
        default_prompt_set("example")


def _rows(tmp_path, prompts):
    path = tmp_path / "prompts.txt"
    path.write_text("\n".join(prompts) + "\n")
    return read_prompts(path)


def test_meshes_are_found_by_slug_row_name_prompt_text_or_a_folder_of_that_name(tmp_path):
    rows = _rows(tmp_path, ["An old sea captain", "a knight", "A cat, sitting", "a dragon"])
    folder = tmp_path / "other"
    folder.mkdir()
    (folder / "an-old-sea-captain.GLB").write_bytes(b"")        # the slug (any case of suffix)
    (folder / "0001-a-knight.obj").write_text("")               # the batch folder name
    (folder / "A cat, sitting.usdc").write_bytes(b"")           # the prompt text itself
    (folder / "a-dragon").mkdir()                               # an exporter's folder
    for name in ("model.obj", "model.mtl", "texture.png"):
        (folder / "a-dragon" / name).write_text("")
    (folder / "notes.txt").write_text("")
    found = find_baseline_meshes([Baseline("other", folder)], rows)["other"]
    assert found == {0: folder / "an-old-sea-captain.GLB", 1: folder / "0001-a-knight.obj",
                     2: folder / "A cat, sitting.usdc", 3: folder / "a-dragon" / "model.obj"}
    assert missing_message([Baseline("other", folder)], {"other": found}, rows) is None


def test_two_candidates_for_one_prompt_are_refused(tmp_path):
    rows = _rows(tmp_path, ["a knight"])
    folder = tmp_path / "other"
    folder.mkdir()
    (folder / "a-knight.obj").write_text("")
    (folder / "a-knight.glb").write_bytes(b"")
    with pytest.raises(EvaluationError, match=r"baseline 'other' has 2 meshes for prompt 'a knight': .*a-knight.glb, "
                                              r".*a-knight.obj; keep one"):
        find_baseline_meshes([Baseline("other", folder)], rows)


def test_missing_meshes_are_listed_with_the_names_looked_for(tmp_path):
    rows = _rows(tmp_path, ["a knight", "an old cat", "a dragon"])
    folder = tmp_path / "other"
    folder.mkdir()
    (folder / "a-knight.obj").write_text("")
    baselines = [Baseline("other", folder)]
    message = missing_message(baselines, find_baseline_meshes(baselines, rows), rows)
    assert message.startswith(f"baseline meshes missing: 'other' ({folder}) lacks 2 of 3: 'an old cat'; 'a dragon' "
                              "(for the first it looked for 0001-an-old-cat.obj|glb|usd… or an-old-cat.obj|glb|usd…")
    assert message.endswith("or pass --skip-missing to leave those prompts out") and "\n" not in message


def test_baseline_options_are_name_equals_folder(tmp_path):
    assert parse_baseline(f"mvdream={tmp_path}") == Baseline("mvdream", tmp_path)
    with pytest.raises(EvaluationError, match=r"--baseline 'mvdream' is not NAME=DIR"):
        parse_baseline("mvdream")
    with pytest.raises(EvaluationError, match=r"baseline 'x': .*nowhere is not a folder"):
        parse_baseline(f"x={tmp_path / 'nowhere'}")
    with pytest.raises(EvaluationError, match=r"baseline name 'a' is given twice"):
        find_baseline_meshes([Baseline("a", tmp_path), Baseline("a", tmp_path)], [])


@pytest.mark.slow  # the CLI resolves the body prior's config (imports anny): ~12 s on 2 cores
def test_eval_without_a_prompts_file_uses_the_geometrys_set(tmp_path):
    """The body prior's set is read (its prompts are what the baseline lacks) before any run starts."""
    from morph_cli.testing import run_cli

    empty = tmp_path / "empty"
    empty.mkdir()
    result = run_cli("eval", "-o", tmp_path / "eval", "--baseline", f"none={empty}")
    assert isinstance(result.exception, EvaluationError), result.output
    assert f"lacks 8 of 8: {THESIS_PROMPT!r}" in str(result.exception)
    assert "morph_body" in result.output and "eval_prompts.csv" in result.output
    assert not (tmp_path / "eval").exists()
    assert Path(default_prompt_set("body")).name == "eval_prompts.csv"
