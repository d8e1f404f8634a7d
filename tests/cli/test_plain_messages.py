"""Messages that say the true cause: an unterminated CSV quote, a folder given for a file (and the
reverse), repeated prompts with one explicit seed — each refused or warned about in one line
naming the value and the fix, before anything runs."""

from __future__ import annotations

import pytest

from morph.batch.prompts import duplicates_warning, read_prompts
from tests.cli.helpers import morph, one_line

SETTINGS = ["--geom", "tiny", "--diffusion", "fake", "optim.iterations=1", "run.device=cpu"]


@pytest.fixture(autouse=True)
def _here(tiny_plugins, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)


def error(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err and "Warning:" not in err, err
    return one_line(err)


@pytest.mark.parametrize("name, text, line", [
    ("open.csv", 'prompt,seed\n"a knight, in armour,1\na cat,2\n', 2),
    ("later.csv", 'prompt\na cat\n\n"a dog\na fox\n', 4),
    ("header.csv", '"prompt\na cat\n', 1),
])
def test_an_unterminated_csv_quote_is_refused_with_its_line(monkeypatch, capsys, tmp_path, name, text, line):
    path = tmp_path / name
    path.write_text(text)
    assert morph(monkeypatch, "batch", path, "-o", tmp_path / "out", *SETTINGS) == 1
    assert error(capsys) == (f"error: {path}:{line}: a double quote opened on this line is never closed, so every "
                             f"line after it would read as one cell; close the quoted cell (\"a knight, in armour\"), "
                             f"or write a quote inside a cell as two (\"\")")
    assert not (tmp_path / "out").exists()


def test_a_folder_given_for_a_file_is_not_called_missing(monkeypatch, capsys, tmp_path):
    (tmp_path / "prompts").mkdir()
    (tmp_path / "settings.yaml").mkdir()
    cases = [
        (["batch", tmp_path / "prompts", "-o", tmp_path / "out", *SETTINGS],
         f"error: prompts file {tmp_path / 'prompts'} is a folder, not a file; pass a .txt (one prompt a line), .csv "
         f"(with a 'prompt' column), .jsonl or .json file"),
        (["run", "-p", "a house", "--config", tmp_path / "settings.yaml", "-o", tmp_path / "r", *SETTINGS],
         f"error: config file {tmp_path / 'settings.yaml'} is a folder, not a file; pass a YAML file with --config"),
    ]
    for args, expected in cases:
        assert morph(monkeypatch, *args) == 1
        assert error(capsys) == expected
    assert not (tmp_path / "out").exists() and not (tmp_path / "r").exists()


@pytest.mark.parametrize("text, expected", [
    ("prompt,seed\na house,7\na tower,1\na house,7\n",
     "lines 2, 4 repeat the prompt 'a house' with the same settings; they get the same seed 7 and make the same "
     "asset — give each row a different seed or remove the copies"),
    ("prompt,seed\na house,7\na house,8\n", None),
    ("prompt,seed\na house,\na house,\n",
     "lines 2, 3 repeat the prompt 'a house' with the same settings; they get the same seed and make the same "
     "asset — give each row its own seed (a seed column or key) or remove the copies"),
])
def test_repeated_prompts_with_one_explicit_seed_are_warned_about(tmp_path, text, expected):
    path = tmp_path / "p.csv"
    path.write_text(text)
    warning = duplicates_warning(path, read_prompts(path))
    assert warning == (f"{path}: {expected}" if expected else None)


def test_warnings_are_one_line_without_source_paths_and_numpy_notes_are_dropped(tmp_path):
    """In a real process (pytest records warnings itself, so this cannot run in-process)."""
    import subprocess
    import sys

    script = ("from morph_cli.console import show_warnings_as_lines\n"
              "show_warnings_as_lines()\n"
              "import warnings, numpy\n"
              "numpy.array([0.0]) / 0.0\n"
              "warnings.warn('run r was made with prior tiny version 1, the installed one is version 2')\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stderr == "warning: run r was made with prior tiny version 1, the installed one is version 2\n"
