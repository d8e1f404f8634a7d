"""Run a conformance suite against an installed plugin (``morph check-plugin KIND:NAME``).

``--set diffusion.model=PATH`` style settings become the suite's ``config_overrides`` (read and
checked as every command's ``KEY=VALUE`` overrides, through :func:`morph.run.resolve_config`), so a plugin whose tests need weights can run them all;
the report counts the tests that were skipped because the weights were missing anyway.
"""

from __future__ import annotations

import dataclasses
import json
import tempfile
from dataclasses import dataclass
from pathlib import Path

from ..errors import ConfigError, PluginError
from ..registry import KINDS, get_plugin_class
from .contract import WEIGHTS_MISSING

__all__ = ["ConformanceReport", "parse_settings", "run_conformance"]

_TEMPLATE = '''
import json
from morph.registry import get_plugin_class
from morph.testing import {suite}


class TestPlugin({suite}):
    plugin = get_plugin_class({kind!r}, {name!r})
    config_overrides = json.loads({overrides!r})
'''


@dataclass
class ConformanceReport:
    """pytest's exit code; tests run (passed, failed or skipped) and those skipped for missing weights."""

    exit_code: int
    tests: int = 0
    skipped_for_weights: int = 0
    weights_reason: str = ""  # the first such skip's message (which weights, where they were looked for)


class _SkipCounter:
    """pytest plugin: counts tests, and tests skipped by the suites' missing-weights skip."""

    def __init__(self) -> None:
        self.tests: set[str] = set()
        self.weights: set[str] = set()
        self.reason = ""

    def pytest_runtest_logreport(self, report) -> None:
        if report.when == "call" or (report.when == "setup" and not report.passed):
            self.tests.add(report.nodeid)
        if report.skipped and isinstance(report.longrepr, tuple):
            message = str(report.longrepr[2])
            if WEIGHTS_MISSING in message:
                self.weights.add(report.nodeid)
                self.reason = self.reason or message.removeprefix("Skipped: ")


def parse_settings(kind: str, name: str, items: list[str]) -> dict:
    """``["diffusion.model=PATH", …]`` (or ``model=PATH``) -> ``{"model": "PATH"}``, checked against the plugin's
    ``Config`` fields and read as every command reads ``KEY=VALUE`` (:func:`morph.run.resolve_config`)."""
    from ..config import plugin_config
    from ..run import resolve_config

    plugin = get_plugin_class(kind, name)
    fields = [field.name for field in dataclasses.fields(plugin.Config)]
    dotlist: list[str] = []
    given: list[str] = []
    for item in items:
        key, sep, value = item.partition("=")
        section, dot, field_name = key.strip().rpartition(".")
        if not sep or not field_name or (dot and section != kind):
            raise ConfigError(f"--set {item!r} is not {kind}.KEY=VALUE (e.g. --set {kind}.{fields[0]}=VALUE)"
                              if fields else f"--set {item!r}: {kind}:{name} has no settings")
        if field_name not in fields:
            from ..registry import closest_match

            hint = closest_match(field_name, fields)
            raise ConfigError(f"--set {item!r}: {kind}:{name} has no setting {field_name!r}"
                              + (f"; did you mean {kind}.{hint}?" if hint else f"; it has {', '.join(fields)}"))
        dotlist.append(f"{kind}.{field_name}={value}")
        given.append(field_name)
        try:  # one item at a time, so that the message names it
            resolve_config(overrides=dotlist[-1:], plugins={kind: name}, sections=(kind,))
        except ConfigError as exc:
            raise ConfigError(f"--set {item!r}: {exc}") from exc
    if not dotlist:
        return {}
    typed = plugin_config(resolve_config(overrides=dotlist, plugins={kind: name}, sections=(kind,)), kind)
    return {field_name: getattr(typed, field_name) for field_name in given}


def run_conformance(kind: str, name: str, pytest_args: list[str], overrides: dict | None = None) -> ConformanceReport:
    """Write a one-class test module for the plugin and run pytest on it (``overrides``: Config values)."""
    import pytest

    from . import SUITE_FOR_KIND

    if kind not in KINDS:
        raise PluginError(f"unknown plugin kind {kind!r} in {kind}:{name}; use KIND:NAME with KIND in {', '.join(KINDS)}")
    get_plugin_class(kind, name)  # fail early with the registry's message
    counter = _SkipCounter()
    with tempfile.TemporaryDirectory(prefix="morph-check-") as tmp:
        path = Path(tmp) / f"test_{kind}_{name}.py"
        path.write_text(_TEMPLATE.format(suite=SUITE_FOR_KIND[kind], kind=kind, name=name,
                                         overrides=json.dumps(overrides or {})))
        code = int(pytest.main([str(path), "-p", "no:cacheprovider", "-q", *pytest_args], plugins=[counter]))
    return ConformanceReport(code, len(counter.tests), len(counter.weights), counter.reason)
