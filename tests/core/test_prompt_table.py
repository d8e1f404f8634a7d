"""Prompt tables: one reader for morph batch/eval, score --prompts and --compare; every form that
was readable before reads the same, and every error names the file and its line."""

from __future__ import annotations

import json

import pytest

from morph.batch.prompts import read_prompts
from morph.errors import ConfigError, InputFileError, PromptTableError
from morph.prompt_table import read_table, table_kind
from morph.scoring.compare import read_comparison_table
from morph.scoring.targets import read_prompts_file


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# --- each old form reads as it did -------------------------------------------------------------

def test_batch_text_csv_and_jsonl_read_as_before(tmp_path):
    text = _write(tmp_path, "p.txt", "# list\n a knight \n\na horse\n")
    assert [(r.prompt, r.settings, r.source) for r in read_prompts(text)] == [
        ("a knight", {}, f"{text}:2"), ("a horse", {}, f"{text}:4")]
    table = _write(tmp_path, "p.csv", 'prompt,seed,sds.cfg_scale\n"a knight, in armour",3,\n#1 hero,,7.5\n')
    assert [(r.prompt, r.settings, r.source) for r in read_prompts(table)] == [
        ("a knight, in armour", {"run.seed": "3"}, f"{table}:2"),
        ("#1 hero", {"sds.cfg_scale": "7.5"}, f"{table}:3")]  # no comments in CSV: '#' is text
    lines = _write(tmp_path, "p.jsonl", '{"prompt": "a knight", "seed": 3, "optim": {"iterations": 5}}\n\n'
                                          '{"prompt": "a horse", "overrides": {"run.device": "1e3"}}\n')
    assert [(r.prompt, r.settings, r.source) for r in read_prompts(lines)] == [
        ("a knight", {"run.seed": 3, "optim.iterations": 5}, f"{lines}:1"),  # JSON keeps its types
        ("a horse", {"run.device": "1e3"}, f"{lines}:3")]


def test_any_other_suffix_is_one_prompt_a_line_for_batch_and_csv_for_score(tmp_path):
    list_file = _write(tmp_path, "prompts.list", "path,prompt\n")
    assert [r.prompt for r in read_prompts(list_file)] == ["path,prompt"]
    score_file = _write(tmp_path, "prompts.txt", "path,prompt\nruns/a,a red thing\n")
    assert read_prompts_file(score_file) == {(tmp_path / "runs/a").resolve(): "a red thing"}
    assert table_kind(list_file, ("prompt",)) == "text" and table_kind(list_file, ("path", "prompt")) == "csv"


def test_score_prompts_json_object_json_list_and_csv_read_alike(tmp_path):
    (tmp_path / "t").mkdir()
    expected = {(tmp_path / "t/a.glb").resolve(): "a red thing", (tmp_path / "runs/b").resolve(): "a blue thing"}
    forms = {
        "p.json": json.dumps({"a.glb": " a red thing", "../runs/b": "a blue thing"}),
        "q.json": json.dumps([{"path": "a.glb", "prompt": "a red thing", "note": "ignored"},
                              {"path": "../runs/b", "prompt": "a blue thing"}], indent=2),
        "p.csv": "path,prompt,note\na.glb,a red thing,x\n../runs/b, a blue thing ,\n",
        "p.jsonl": '{"path": "a.glb", "prompt": "a red thing"}\n{"path": "../runs/b", "prompt": "a blue thing"}\n',
    }
    for name, text in forms.items():
        assert read_prompts_file(_write(tmp_path / "t", name, text)) == expected, name


def test_comparison_table_csv_json_and_jsonl_read_alike(tmp_path):
    rows = [{"method": "ours", "prompt": "a cat", "path": "runs/cat"},
            {"method": "mvdream", "prompt": "a cat", "path": "meshes/cat.glb"}]
    from_csv = read_comparison_table(_write(tmp_path, "c.csv", "method,prompt,path\nours,a cat,runs/cat\n"
                                                               "mvdream,a cat,meshes/cat.glb\n"))
    from_json = read_comparison_table(_write(tmp_path, "c.json", json.dumps(rows)))
    from_jsonl = read_comparison_table(_write(tmp_path, "c.jsonl", "\n".join(json.dumps(r) for r in rows)))
    assert from_csv == from_json == from_jsonl
    assert [e.path for e in from_csv] == [(tmp_path / "runs/cat").resolve(), (tmp_path / "meshes/cat.glb").resolve()]


# --- what the one format adds (supersets of every old form) ------------------------------------

def test_a_json_list_is_a_batch_prompts_file_like_jsonl(tmp_path):
    listed = _write(tmp_path, "p.json", '[\n  {"prompt": "a knight", "seed": 3},\n  {"prompt": "a horse"}\n]\n')
    rows = read_prompts(listed)
    assert [(r.prompt, r.values, r.source) for r in rows] == [
        ("a knight", {"run.seed": 3}, f"{listed}:2"), ("a horse", {}, f"{listed}:3")]


def test_a_byte_order_mark_spaces_in_the_header_and_trailing_empty_cells_are_accepted(tmp_path):
    path = tmp_path / "p.csv"
    path.write_bytes("\ufeffpath , prompt\nruns/a,a red thing,,\n".encode("utf-8"))
    assert read_prompts_file(path) == {(tmp_path / "runs/a").resolve(): "a red thing"}
    assert [r.prompt for r in read_prompts(_write(tmp_path, "b.csv", "prompt,seed\na knight,3,\n"))] == ["a knight"]


def test_table_rows_keep_json_types_and_text_cells_stay_text(tmp_path):
    json_rows = read_table(_write(tmp_path, "t.jsonl", '{"prompt": "a", "seed": 3, "x": null}\n'), ("prompt",))
    csv_rows = read_table(_write(tmp_path, "t.csv", "prompt,seed\na,3\n"), ("prompt",))
    assert json_rows[0].cells == {"prompt": "a", "seed": 3, "x": None} and json_rows[0].from_json
    assert csv_rows[0].cells == {"prompt": "a", "seed": "3"} and not csv_rows[0].from_json
    assert json_rows[0].text("seed") == csv_rows[0].text("seed") == "3" and json_rows[0].text("x") == ""


# --- errors name the file and the line ---------------------------------------------------------

#: (reader, file name, text, line, message): the batch/eval reader and the score --prompts reader
ROW_ERRORS = [
    (read_prompts, "p.csv", "prompt,seed\na knight,3\na horse, in armour,4\n", 3,
     "more cells than the header has columns"),
    (read_prompts, "p.csv", "seed\n3\n", 1, "the header ['seed'] has no 'prompt' column; the first line must name "
                                             "the columns, e.g. prompt,geometry,seed"),
    (read_prompts, "p.jsonl", '{"prompt": "a"}\n\n{"seed": 3}\n', 3, 'the object has no "prompt" key'),
    (read_prompts, "p.jsonl", '{"prompt": "a"}\n[1, 2]\n', 2, "each row must be a JSON object such as"),
    (read_prompts, "p.json", '[\n {"prompt": "a"},\n {"seed": 3}\n]', 3, 'the object has no "prompt" key'),
    (read_prompts, "p.json", '[\n {"prompt": "a"},\n {"prompt": }\n]', 3, "not valid JSON (Expecting value, column 13)"),
    (read_prompts_file, "p.json", '[{"path": "a.glb", "prompt": "a"},\n {"path": "b.glb"}]', 2,
     'the object has no "prompt" key'),
    (read_prompts_file, "p.json", '{"a.glb": "a red thing",\n "b.glb": "  "}', 2,
     "entry 'b.glb' needs a path and a non-empty prompt"),
    (read_prompts_file, "p.csv", "path,prompt\na.glb,a\n\nb.glb,\n", 4, "entry 'b.glb' needs a path and a non-empty prompt"),
    (read_prompts_file, "p.json", '{"a.glb": ["a"]}', 1, 'prompt must be text, not ["a"]'),
]


@pytest.mark.parametrize("reader, name, text, line, message", ROW_ERRORS,
                         ids=[f"{case[0].__name__}-{index}" for index, case in enumerate(ROW_ERRORS)])
def test_row_errors_name_the_file_and_line_in_one_line(tmp_path, reader, name, text, line, message):
    path = _write(tmp_path, name, text)
    with pytest.raises(PromptTableError) as caught:
        reader(path)
    assert str(caught.value).startswith(f"{path}:{line}: {message}"), str(caught.value)
    assert "\n" not in str(caught.value)


def test_file_level_errors_name_the_file_and_are_config_and_input_file_errors(tmp_path):
    cases = {
        tmp_path / "missing.csv": "does not exist; pass a .txt (one prompt a line), .csv (with a 'prompt' column)",
        _write(tmp_path, "empty.txt", "# only a comment\n\n"): "holds no prompts",
        _write(tmp_path, "object.json", '{"a": "b"}'): 'the file must hold a list of objects such as [{"prompt": '
                                                       '"a knight"}]',
    }
    binary = tmp_path / "binary.txt"
    binary.write_bytes(b"a knight\x00\x01")
    cases[binary] = "holds NUL bytes"
    latin = tmp_path / "latin.csv"
    latin.write_bytes("prompt\ncaf\xe9\n".encode("latin-1"))
    cases[latin] = "is not UTF-8 text (undecodable byte at offset 10"
    for path, message in cases.items():
        with pytest.raises(PromptTableError) as caught:
            read_prompts(path)
        assert str(path) in str(caught.value) and message in str(caught.value), str(caught.value)
        assert isinstance(caught.value, ConfigError) and isinstance(caught.value, InputFileError)


def test_a_quoted_line_break_in_a_csv_cell_reads_as_one_space_and_rows_keep_their_first_line(tmp_path):
    """Spreadsheets write a cell typed over two lines as one quoted cell holding a line break."""
    path = _write(tmp_path, "p.csv", 'prompt,seed\n"a knight\nin armour",3\n\n"a horse,\r\n  grey",4\nplain,5\n')
    rows = read_table(path, ("prompt",), "prompts file")
    assert [row.cells["prompt"] for row in rows] == ["a knight in armour", "a horse, grey", "plain"]
    assert [row.source for row in rows] == [f"{path}:2", f"{path}:5", f"{path}:7"]
    assert [row.prompt for row in read_prompts(path)] == ["a knight in armour", "a horse, grey", "plain"]
