"""Run a conformance suite against an installed plugin (``morph check-plugin KIND:NAME``)."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from ..errors import PluginError
from ..registry import KINDS, get_plugin_class

_TEMPLATE = '''
import json
from morph.registry import get_plugin_class
from morph.testing import {suite}


class TestPlugin({suite}):
    plugin = get_plugin_class({kind!r}, {name!r})
    config_overrides = json.loads({overrides!r})
'''


def run_conformance(kind: str, name: str, pytest_args: list[str], overrides: dict | None = None) -> int:
    """Write a one-class test module for the plugin and run pytest on it; returns pytest's exit code."""
    import pytest

    from . import SUITE_FOR_KIND

    if kind not in KINDS:
        raise PluginError(f"unknown plugin kind {kind!r} in {kind}:{name}; use KIND:NAME with KIND in {', '.join(KINDS)}")
    get_plugin_class(kind, name)  # fail early with the registry's message
    with tempfile.TemporaryDirectory(prefix="morph-check-") as tmp:
        path = Path(tmp) / f"test_{kind}_{name}.py"
        path.write_text(_TEMPLATE.format(suite=SUITE_FOR_KIND[kind], kind=kind, name=name,
                                         overrides=json.dumps(overrides or {})))
        return int(pytest.main([str(path), "-p", "no:cacheprovider", "-q", *pytest_args]))
