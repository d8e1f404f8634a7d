"""Prompts files: the three formats, per-row overrides, stable folder names, clear errors."""

from __future__ import annotations

import pytest

from morph.batch.prompts import read_prompts, slugify
from morph.config import values_layer
from morph.errors import ConfigError


def test_text_file_skips_blank_lines_and_comments_without_shifting_indices(tmp_path):
    path = tmp_path / "prompts.txt"
    path.write_text("# studio list\nan old sea captain\n\n  a knight  \n# later\na horse\n")
    rows = read_prompts(path)
    assert [r.prompt for r in rows] == ["an old sea captain", "a knight", "a horse"]
    assert [r.name for r in rows] == ["0000-an-old-sea-captain", "0001-a-knight", "0002-a-horse"]
    assert all(r.overrides == {} for r in rows)
    assert rows[1].source.endswith("prompts.txt:4")


def test_csv_columns_become_overrides_and_empty_cells_mean_none(tmp_path):
    path = tmp_path / "prompts.csv"
    path.write_text('prompt,geometry,seed,sds.cfg_scale\n"a knight, in armour",ictface,3,\na horse,,,7.5\n')
    rows = read_prompts(path)
    assert rows[0].prompt == "a knight, in armour"
    assert rows[0].overrides == {"geometry.name": "ictface", "run.seed": "3"}
    assert rows[1].overrides == {"sds.cfg_scale": "7.5"}


def test_jsonl_keeps_value_types_and_flattens_nested_keys(tmp_path):
    path = tmp_path / "prompts.jsonl"
    path.write_text('{"prompt": "a knight", "seed": 3, "optim": {"iterations": 5}}\n\n'
                    '{"prompt": "a horse", "overrides": {"run.device": "1e3", "optim.betas": [0.9, 0.9]}}\n')
    rows = read_prompts(path)
    assert all(r.overrides == {} for r in rows)  # typed values, never dotlist text to re-parse
    assert rows[0].values == {"run.seed": 3, "optim.iterations": 5}
    parsed = [values_layer(r.values) for r in rows]  # the layer resolve_config merges
    assert parsed[0].run.seed == 3 and parsed[0].optim.iterations == 5
    assert parsed[1].run.device == "1e3"  # a string that looks like a number stays a string
    assert list(parsed[1].optim.betas) == [0.9, 0.9]


def test_unknown_column_is_named_with_its_line_and_a_suggestion(tmp_path):
    path = tmp_path / "prompts.csv"
    path.write_text("prompt,sed\na knight,3\n")
    with pytest.raises(ConfigError, match=r"prompts.csv:2: unknown column 'sed'; did you mean 'seed'"):
        read_prompts(path)


def test_keys_batch_sets_itself_are_refused(tmp_path):
    path = tmp_path / "prompts.jsonl"
    path.write_text('{"prompt": "a knight", "run.output": "/elsewhere"}\n')
    with pytest.raises(ConfigError, match="run.output is set by morph batch"):
        read_prompts(path)


@pytest.mark.parametrize("content, message", [
    ("geometry,seed\nbody,1\n", "no 'prompt' column"),
    ("prompt\n", "holds no prompts"),
])
def test_bad_csv_files(tmp_path, content, message):
    path = tmp_path / "prompts.csv"
    path.write_text(content)
    with pytest.raises(ConfigError, match=message):
        read_prompts(path)


def test_bad_jsonl_line_names_the_line(tmp_path):
    path = tmp_path / "prompts.jsonl"
    path.write_text('{"prompt": "ok"}\n{"prompt": \n')
    with pytest.raises(ConfigError, match=r"prompts.jsonl:2: not valid JSON"):
        read_prompts(path)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        read_prompts(tmp_path / "nope.txt")


def test_slugs_are_ascii_and_bounded():
    assert slugify("Café — Ünïcode!  prompt") == "cafe-unicode-prompt"
    assert slugify("日本") == "prompt"
    assert len(slugify("x" * 200)) == 40


def test_index_width_grows_with_the_batch(tmp_path):
    path = tmp_path / "prompts.txt"
    path.write_text("\n".join(f"p{i}" for i in range(10001)))
    rows = read_prompts(path)
    assert rows[0].name == "00000-p0" and rows[-1].name == "10000-p10000"
