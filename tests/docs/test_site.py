"""The documentation cannot rot: the site builds strictly, links resolve, getting started runs as written."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
# Markdown links and images: [text](target) and ![alt](target); the target up to the first space or ")".
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)


def _sphinx(source: Path, out: Path) -> subprocess.CompletedProcess:
    """Build ``source`` as CI does: every warning an error, all warnings reported."""
    return subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
                           str(source), str(out)], capture_output=True, text=True)


def _github_anchor(heading: str) -> str:
    """The anchor GitHub (and MyST's ``myst_heading_anchors``) gives a heading's text."""
    text = re.sub(r"[`*_]", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    text = FENCE.sub("", page.read_text())
    return {_github_anchor(line.lstrip("#")) for line in text.splitlines() if re.match(r"#{1,6} ", line)}


def _broken_links(page: Path) -> list[str]:
    """Every relative link of ``page`` whose file or heading does not exist, as ``target``."""
    broken = []
    for target in LINK.findall(FENCE.sub("", page.read_text())):
        if re.match(r"[a-z]+:", target):
            continue
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        if not file.exists():
            broken.append(target)
        elif anchor and file.suffix == ".md" and anchor not in _anchors(file):
            broken.append(target)
    return broken


@pytest.mark.parametrize("name", ["README.md", "CONTRIBUTING.md"])
def test_top_level_pages_link_to_pages_and_headings_that_exist(name):
    assert _broken_links(ROOT / name) == []


def test_a_broken_link_is_found_by_the_link_check(tmp_path):
    (tmp_path / "guide.md").write_text("# A guide\n\n## Real heading\n")
    page = tmp_path / "page.md"
    page.write_text("[ok](guide.md#real-heading) [gone](missing.md) [bad](guide.md#no-such-heading)\n"
                    "```text\n[in code](not-a-link.md)\n```\n")
    assert _broken_links(page) == ["missing.md", "guide.md#no-such-heading"]


def test_the_readme_is_short_and_says_how_to_build_the_docs():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 220
    assert "sphinx-build -W --keep-going -b html docs docs/_build/html" in readme


@pytest.mark.slow
def test_the_site_builds_without_a_warning(tmp_path):
    result = _sphinx(DOCS, tmp_path / "html")
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "html" / "getting-started.html").exists()
    assert (tmp_path / "html" / "reference" / "cli.html").exists()


@pytest.mark.slow
def test_a_link_to_a_missing_page_or_heading_fails_the_build(tmp_path):
    copy = tmp_path / "repo"
    shutil.copytree(DOCS, copy / "docs", ignore=shutil.ignore_patterns("_build"))
    for name in ("CONTRIBUTING.md", "CHANGELOG.md"):  # included by docs/development/
        shutil.copy(ROOT / name, copy / name)
    page = copy / "docs" / "getting-started.md"
    page.write_text(page.read_text() + "\n[gone](guides/no-such-page.md) and "
                    "[wrong](guides/files.md#no-such-heading)\n")
    result = _sphinx(copy / "docs", tmp_path / "html")
    assert result.returncode != 0
    assert "no-such-page" in result.stderr and "no-such-heading" in result.stderr, result.stderr


def _tiny_model_commands() -> str:
    """The shell blocks of getting started's CPU section, in order, as one script."""
    text = (DOCS / "getting-started.md").read_text()
    section = text.split("## On a CPU, with tiny models", 1)[1].split("\n## ", 1)[0]
    blocks = [body for lang, body in FENCE.findall(section) if lang == "bash"]
    assert len(blocks) >= 3, "getting started lost its CPU commands"
    return "set -euo pipefail\n" + "\n".join(blocks)


@pytest.mark.slow
def test_getting_started_runs_as_written_on_the_tiny_models(tmp_path):
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    result = subprocess.run(["bash", "-c", _tiny_model_commands()], cwd=tmp_path, env=env,
                            capture_output=True, text=True, timeout=1800)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    run = tmp_path / "runs" / "captain"
    for name in ("run.json", "mesh.glb", "mesh.usdc", "mesh.obj", "turntable.png"):
        assert (run / name).exists(), f"{name} missing from the tiny run"
    walk = tmp_path / "runs" / "captain-walk"
    for name in ("mesh.glb", "frames.png"):
        assert (walk / name).exists(), f"{name} missing from the walk"
    assert (tmp_path / "runs" / "keeper" / "run.json").exists(), "the Python example made no run"
    assert result.stdout.strip().endswith("runs/keeper"), result.stdout[-500:]
