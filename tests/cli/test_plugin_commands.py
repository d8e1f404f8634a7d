"""Plugins bring their own commands: `morph dev` from morph-diffusion, `morph metric` from morph-metrics.

Each comes through the plugin's `morph.hooks` entry point, so without the plugin the command is
gone and everything else still works (and `morph score` names the package to install).
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from tests.core.distributions import morph_without


def _morph(*args: str, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "morph_cli", *args], capture_output=True, text=True,
                          env=dict(os.environ, COLUMNS="200", **env))


def _commands(help_text: str) -> set[str]:
    return {line.split()[1] for line in help_text.splitlines() if line.startswith("│ ") and len(line.split()) > 1}


def test_plugin_commands_are_listed_with_the_plugins_installed():
    result = _morph("--help")
    assert result.returncode == 0, result.stderr
    assert {"dev", "metric", "run", "score"} <= _commands(result.stdout)
    assert "export-clip" in _morph("metric", "--help").stdout
    assert "tiny-models" in _morph("dev", "--help").stdout


@pytest.mark.slow  # two CLI subprocesses, one of them renders nothing but imports torch (~10 s)
def test_uninstalled_metrics_plugin_removes_its_command_and_nothing_else(tmp_path):
    help_result = morph_without("morph-metrics", "morph_metrics", "--help")
    assert help_result.returncode == 0, help_result.stderr
    commands = _commands(help_result.stdout)
    assert "metric" not in commands and {"dev", "run", "score", "list-plugins"} <= commands
    assert "warning" not in help_result.stderr  # no hook plugin failed

    (tmp_path / "box.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    score = morph_without("morph-metrics", "morph_metrics", "score", str(tmp_path / "box.obj"), "-p", "a box")
    assert score.returncode == 1
    message = " ".join(score.stderr.split())
    assert "no metric plugin named 'mvclip'" in message and "pip install morph-metrics" in message
    assert "Traceback" not in score.stderr


def test_morph_plugins_allow_list_also_selects_hook_commands():
    result = _morph("--help", MORPH_PLUGINS="body,torch,sd15")
    commands = _commands(result.stdout)
    assert "metric" not in commands  # morph-metrics provides no allowed plugin
    assert "dev" in commands  # morph-diffusion provides sd15
    assert "metric" in _commands(_morph("--help", MORPH_PLUGINS="body,torch,sd15,hooks:metrics").stdout)


def test_a_broken_hooks_module_is_reported_and_breaks_nothing_else(tmp_path):
    from tests.core.distributions import write_distribution

    write_distribution(tmp_path, "morph-broken", {"morph.hooks": {"broken": "morph_broken_hooks"}},
                       {"morph_broken_hooks": "raise RuntimeError('half-installed')\n"})
    env = {"PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    result = _morph("--help", **env)
    assert result.returncode == 0
    assert {"dev", "metric", "run"} <= _commands(result.stdout)  # the other plugins' commands stay
    assert "morph-broken" in result.stderr and "half-installed" in result.stderr
