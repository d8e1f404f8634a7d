"""morph's pytest plugin gives a plugin's tests outside this repository their fixtures, and is loaded once.

A third party's tests get ``tiny_plugins`` and ``blender`` from the plugin alone (no conftest of this
repository); in the repository, the root ``conftest.py`` registers it only when morph's ``pytest11``
entry point did not (an install older than it), so naming it again never registers it twice.
"""

from __future__ import annotations

import os
import subprocess
import sys
from importlib.metadata import entry_points

import pytest

from tests.source_tree import ROOT

pytestmark = pytest.mark.slow  # pytest processes that import torch: a few seconds each

THIRD_PARTY_TEST = '''
import pytest

from morph.registry import get_plugin_class


def test_the_tiny_plugins_are_registered_for_the_test(tiny_plugins):
    assert get_plugin_class("geometry", "tiny").name == "tiny"
    assert get_plugin_class("diffusion", "fake").name == "fake"


@pytest.mark.slow
def test_blender_is_a_path_or_a_skip(blender):
    assert blender.endswith("blender")
'''


def _pytest(cwd, *args: str) -> subprocess.CompletedProcess:
    env = {key: value for key, value in os.environ.items() if key not in ("PYTEST_ADDOPTS", "MORPH_REQUIRE_BLENDER")}
    return subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", *args],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


def _installed_entry_point() -> bool:
    return any(ep.value == "morph.testing.pytest_plugin" for ep in entry_points(group="pytest11"))


def test_a_plugins_tests_outside_the_repository_get_the_fixtures(tmp_path):
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "test_mine.py").write_text(THIRD_PARTY_TEST)
    (tmp_path / "pyproject.toml").write_text('[tool.pytest.ini_options]\naddopts = "-ra --strict-markers"\n')
    # an environment set up before the entry point existed names the plugin; a fresh install needs nothing
    load = [] if _installed_entry_point() else ["-p", "morph.testing.pytest_plugin"]
    result = _pytest(tmp_path, *load, "tests")
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-3000:]
    assert f"rootdir: {tmp_path}" in output
    assert "2 passed" in output or ("1 passed" in output and "1 skipped" in output)  # blender: passed or skipped
    assert str(ROOT / "conftest.py") not in output


@pytest.mark.parametrize("route", ["entry point or root conftest", "-p MODULE"])
def test_the_plugin_is_registered_once_in_the_repository(route):
    """With the entry point installed, pytest loads it (``-p`` would then be a second registration, which pytest
    refuses for any plugin); without, the root conftest does, and a ``-p`` naming the module is not doubled."""
    if route == "-p MODULE" and _installed_entry_point():
        pytest.skip("morph's entry point is installed: pytest itself loads the plugin (name it as -p morph)")
    load = ["-p", "morph.testing.pytest_plugin"] if route == "-p MODULE" else []
    result = _pytest(ROOT, "-n", "0", "--trace-config", *load, "tests/core/test_errors.py")
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-3000:]
    assert "4 passed" in output
    assert output.count("PLUGIN registered: <module 'morph.testing.pytest_plugin'") == 1, output[-3000:]
