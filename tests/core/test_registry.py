"""Plugin discovery: listing without imports, lazy import, errors users see."""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
from dataclasses import dataclass

import pytest

from morph.errors import DuplicatePluginError, PluginError, PluginImportError, PluginNotFoundError
from morph.registry import get_plugin_class, list_plugins, register_plugin, unregister_plugin

from .distributions import write_distribution

BUILT_IN = {("geometry", "body"), ("geometry", "ictface"), ("renderer", "torch"), ("renderer", "moderngl"),
            ("diffusion", "sd15"), ("diffusion", "lora"), ("diffusion", "mvdream"), ("metric", "mvclip")}

BROKEN_MODULE = "raise RuntimeError('this plugin is broken on purpose')\n"


@pytest.fixture
def site(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    yield tmp_path
    importlib.invalidate_caches()


def _morph(*args, env_extra=None, pythonpath=None):
    env = dict(os.environ, **(env_extra or {}))
    if pythonpath:
        env["PYTHONPATH"] = os.pathsep.join([str(pythonpath), env.get("PYTHONPATH", "")])
    return subprocess.run([sys.executable, "-m", "morph_cli", *args], capture_output=True, text=True, env=env)


def test_every_builtin_plugin_is_listed_and_imports():
    infos = {(i.kind, i.name): i for i in list_plugins(check=True)}
    assert BUILT_IN <= set(infos)
    broken = {key: infos[key].error for key in BUILT_IN if infos[key].status != "ok"}
    assert not broken, broken


def test_listing_does_not_import_plugins():
    code = ("import sys, morph.registry as r; r.list_plugins(); "
            "print(any(m.startswith(('morph_body', 'morph_diffusion', 'morph_renderers', 'torch')) for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_example_third_party_plugin_is_listed_ok():
    result = _morph("list-plugins", "--check", "--json")
    assert result.returncode == 0, result.stderr
    rows = {(r["kind"], r["name"]): r for r in json.loads(result.stdout)}
    assert rows[("geometry", "example")]["status"] == "ok"
    assert rows[("geometry", "example")]["distribution"] == "morph-example-prior"


def test_unknown_name_lists_installed_and_suggests():
    with pytest.raises(PluginNotFoundError) as info:
        get_plugin_class("renderer", "torhc")
    message = str(info.value)
    assert "'torhc'" in message and "moderngl" in message and "Did you mean 'torch'?" in message


def test_broken_plugin_is_reported_and_breaks_nothing_else(site):
    write_distribution(site, "morph-broken", {"morph.geometry": {"broken": "morph_broken_mod:Prior"}},
                       {"morph_broken_mod": BROKEN_MODULE})
    result = _morph("list-plugins", "--check", "--json", pythonpath=site)
    assert result.returncode == 0, result.stderr
    rows = {(r["kind"], r["name"]): r for r in json.loads(result.stdout)}
    assert rows[("geometry", "broken")]["status"] == "error"
    assert "broken on purpose" in rows[("geometry", "broken")]["error"]
    assert rows[("geometry", "example")]["status"] == "ok"
    help_result = _morph("run", "--help", pythonpath=site)
    assert help_result.returncode == 0 and "--prompt" in help_result.stdout
    with pytest.raises(PluginImportError, match="morph-broken.*broken on purpose"):
        get_plugin_class("geometry", "broken")


def test_duplicate_names_name_both_distributions(site):
    write_distribution(site, "morph-rival", {"morph.renderer": {"torch": "morph_rival_mod:Renderer"}},
                       {"morph_rival_mod": "class Renderer: pass\n"})
    write_distribution(site, "morph-twin", {"morph.renderer": {"twin": "morph_twin_a:Renderer"}},
                       {"morph_twin_a": "class Renderer: pass\n"})
    write_distribution(site, "morph-twin-fork", {"morph.renderer": {"twin": "morph_twin_b:Renderer"}},
                       {"morph_twin_b": "class Renderer: pass\n"})
    twins = [info for info in list_plugins("renderer") if info.name == "twin"]
    assert sorted(info.distribution for info in twins) == ["morph-twin", "morph-twin-fork"]
    torch_rows = [info for info in list_plugins("renderer") if info.name == "torch"]
    assert sorted(info.distribution for info in torch_rows) == ["morph-renderers", "morph-rival"]
    with pytest.raises(DuplicatePluginError) as info:
        get_plugin_class("renderer", "twin")
    assert "morph-twin (morph_twin_a:Renderer) and morph-twin-fork (morph_twin_b:Renderer)" in str(info.value)
    assert get_plugin_class("renderer", "moderngl").name == "moderngl"  # other names are unaffected


@pytest.mark.slow
def test_a_duplicate_name_breaks_neither_listing_nor_other_plugins_runs(site, tmp_path):
    """A second distribution registering `torch`: listed twice, and only choosing `torch` fails."""
    write_distribution(site, "morph-rival", {"morph.renderer": {"torch": "morph_rival_mod:Renderer"}},
                       {"morph_rival_mod": "raise RuntimeError('must never be imported')\n"})
    listing = _morph("list-plugins", "--check", "--json", pythonpath=site)
    assert listing.returncode == 0, listing.stderr
    rows = json.loads(listing.stdout)
    torch_rows = [r for r in rows if (r["kind"], r["name"]) == ("renderer", "torch")]
    assert sorted(r["distribution"] for r in torch_rows) == ["morph-renderers", "morph-rival"]
    assert all(r["status"] == "error" and "pip uninstall morph-rival" in r["error"] for r in torch_rows)
    assert {(r["kind"], r["name"]): r["status"] for r in rows}[("geometry", "example")] == "ok"
    table = _morph("list-plugins", pythonpath=site)
    assert table.returncode == 0 and "morph-rival" in table.stdout and "Traceback" not in table.stderr

    args = ["run", "--print-config", "--geom", "example", "--diffusion", "sd15", "-p", "a lamp"]
    other = _morph(*args, "--renderer", "moderngl", pythonpath=site)
    assert other.returncode == 0, other.stderr
    assert "name: moderngl" in other.stdout
    chosen = _morph(*args, "--renderer", "torch", pythonpath=site)
    assert chosen.returncode == 1 and "Traceback" not in chosen.stderr
    message = " ".join(chosen.stderr.split())
    assert "'torch' is registered by 2 distributions" in message and "morph-rival" in message
    assert "morph-renderers" in message


def test_allow_list_and_autoload_switch(monkeypatch):
    monkeypatch.setenv("MORPH_PLUGINS", "renderer:torch,body")
    names = {(i.kind, i.name) for i in list_plugins()}
    assert names == {("renderer", "torch"), ("geometry", "body")}
    monkeypatch.delenv("MORPH_PLUGINS")
    monkeypatch.setenv("MORPH_DISABLE_PLUGIN_AUTOLOAD", "1")
    assert list_plugins() == []


def test_plugin_registered_in_code_is_found(monkeypatch):
    monkeypatch.setenv("MORPH_DISABLE_PLUGIN_AUTOLOAD", "1")

    class Dummy:
        name, api_version, description = "dummy", 1, "a test renderer"

        @dataclass
        class Config:
            pass

    register_plugin("renderer", Dummy)
    try:
        assert get_plugin_class("renderer", "dummy") is Dummy
        assert [i.name for i in list_plugins("renderer")] == ["dummy"]
    finally:
        unregister_plugin("renderer", "dummy")


def test_wrong_api_version_is_refused(monkeypatch):
    class Future:
        name, api_version, description = "future", 99, ""

        @dataclass
        class Config:
            pass

    register_plugin("metric", Future)
    try:
        with pytest.raises(PluginError, match="API 99"):
            get_plugin_class("metric", "future")
    finally:
        unregister_plugin("metric", "future")
