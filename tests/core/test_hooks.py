"""Broadcast hooks: a third-party distribution adds a CLI command; a misspelled hook fails."""

from __future__ import annotations

import os
import subprocess
import sys

import pluggy
import pytest

from morph.hooks import HookSpecs, hookimpl

from .distributions import write_distribution

HOOK_MODULE = '''
import typer
from morph.hooks import hookimpl

@hookimpl
def morph_register_commands(app):
    @app.command("hello")
    def hello(name: str = "world"):
        """Say hello (added by a hook plugin)."""
        typer.echo(f"hello {name}")
'''


def test_hook_plugin_adds_a_command(tmp_path):
    write_distribution(tmp_path, "morph-hello", {"morph.hooks": {"hello": "morph_hello_hooks"}},
                       {"morph_hello_hooks": HOOK_MODULE})
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    result = subprocess.run([sys.executable, "-m", "morph_cli", "hello", "--name", "artist"],
                            capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "hello artist"


def test_misspelled_hook_is_an_error():
    class Typo:
        @hookimpl
        def morph_on_stepp(self, step, record):
            pass

    manager = pluggy.PluginManager("morph")
    manager.add_hookspecs(HookSpecs)
    manager.register(Typo())
    with pytest.raises(pluggy.PluginValidationError, match="morph_on_stepp"):
        manager.check_pending()
