"""The docs' command reference is generated from the CLI and must not drift; the README's commands are CI's."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from morph_cli.reference import END, REFERENCE_PAGE, START, render_reference

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"


def test_reference_page_matches_the_cli():
    text = (ROOT / REFERENCE_PAGE).read_text()
    block = START + text.split(START, 1)[1].split(END, 1)[0] + END
    assert block == render_reference(), "run: python -m morph_cli.reference --write"


def test_every_command_has_help():
    lines = render_reference().splitlines()
    headings = [i for i, line in enumerate(lines) if line.startswith("## ")]
    commands = {lines[i].strip("# `") for i in headings}
    assert {"morph run", "morph batch", "morph prior build", "morph score", "morph edit"} <= commands
    for i in headings:
        summary = next(line for line in lines[i + 1:] if line.strip())
        assert not summary.startswith(("- ", "## ")), f"{lines[i]} has no help text"


def test_help_runs_without_torch():
    code = "import sys; from morph_cli.app import app; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_readme_test_command_is_what_ci_runs():
    ci = (README.parent / ".ci" / "run").read_text()
    assert "pip install -r requirements.txt" in README.read_text() and "pip install -r requirements.txt" in ci
    assert "\npython -m pytest\n" in README.read_text() and "\npython -m pytest\n" in ci
