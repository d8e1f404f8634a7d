"""Broadcast hooks (pluggy), group ``morph.hooks``.

Plugins implement them with ``@morph.hookimpl``; distributions register a module or object
under the ``morph.hooks`` entry-point group. ``check_pending()`` makes a misspelled hook fail.

The in-tree plugins use the same path: ``morph dev tiny-models`` is added by ``morph-diffusion``'s
hooks module, ``morph metric export-clip`` by ``morph-metrics``'s, so uninstalling a plugin
removes its commands and nothing else.

``MORPH_PLUGINS`` (see :mod:`morph.registry`) also filters hooks: when it is set, a hooks entry
point is loaded only if its distribution provides an allowed plugin, or it is named itself
(``hooks:NAME``). A hooks module must not import torch at import time (``morph --help`` loads
every one of them); import heavy code inside the hook or the commands it adds.
"""

from __future__ import annotations

import os
from importlib import metadata
from typing import Any

import pluggy

__all__ = ["hookspec", "hookimpl", "HookSpecs", "get_plugin_manager", "reset_plugin_manager", "hook_entry_points",
           "hook_load_errors"]

hookspec = pluggy.HookspecMarker("morph")
hookimpl = pluggy.HookimplMarker("morph")


class HookSpecs:
    @hookspec
    def morph_register_commands(self, app: Any) -> None:
        """Add Typer commands or sub-apps to the ``morph`` CLI (``app`` is a ``typer.Typer``)."""

    @hookspec
    def morph_on_step(self, step: int, record: dict) -> None:
        """Called after every optimisation step with the step's log record."""

    @hookspec
    def morph_doctor_checks(self, config: Any) -> list:
        """Lines for ``morph doctor``: a list of :class:`morph.doctor.Check` (or dicts of its fields).

        ``config``: the resolved run config when doctor was given one (``--config``, KEY=VALUE),
        else None (check the plugin's defaults). Offline and quick: look for files (e.g. weights
        in the Hugging Face cache), never download or load a model.
        """

    @hookspec
    def morph_tiny_models(self, folder: Any, seed: int) -> dict | None:
        """Write this plugin's tiny random-weight models for ``morph dev tiny-models DIR``.

        ``folder``: the (temporary) tiny-models folder; write one subfolder of it. Return
        ``{"path": subfolder name, "what": one line saying what it is (and that its weights are
        random), "use": a command that uses it, with {path} standing for the subfolder's full path}``,
        or None when this plugin has nothing to add here (e.g. an optional dependency is missing:
        then ``"skipped"``: why, instead of "path").
        """

    @hookspec
    def morph_bench_models(self, folder: Any, seed: int) -> dict | None:
        """Tiny random-weight models a benchmark runs with (``morph bench contention``, the GPU
        check's run), so the bench asks the plugin instead of naming its command or files.

        ``folder``: a folder for the benchmark's models (``pathlib.Path``, absent or empty); write
        this plugin's under a subfolder of it. Return ``{plugin name: {dotted config key: value}}``,
        the overrides that select each model (e.g. ``{"sd15": {"diffusion.model": PATH}}``), or None
        when this plugin has none.
        """

    @hookspec
    def morph_weight_sources(self, config: Any) -> list:
        """The weights this plugin downloads by default: a list of :class:`morph.weight_sources.DefaultSource`
        (``morph weights list|fetch``, ``morph doctor``). ``config``: a resolved run config whose
        settings replace the defaults, else None. Building the list must not touch the network."""

    @hookspec
    def morph_asset_catalogues(self) -> list:
        """The layer assets this plugin offers: a list of :class:`morph.layers.AssetCatalogue`
        (``morph assets list|fetch``). Building the list must not touch the network or import torch."""

    @hookspec
    def morph_bench_suites(self) -> list:
        """Benchmark suites this plugin adds to ``morph bench``: a list of ``morph.bench.BenchSuite``
        (name, ``run(device, options) -> dict``); e.g. morph-diffusion's full-size MVDream step."""


_manager: pluggy.PluginManager | None = None
_load_errors: list[str] = []


def get_plugin_manager() -> pluggy.PluginManager:
    """The manager with every allowed ``morph.hooks`` entry point registered.

    A hooks module that fails to import is left out and remembered (:func:`hook_load_errors`,
    shown by the CLI and ``morph doctor``): a broken plugin breaks nothing else.
    """
    global _manager
    if _manager is None:
        manager = pluggy.PluginManager("morph")
        manager.add_hookspecs(HookSpecs)
        _load_errors.clear()
        for ep in hook_entry_points():
            if manager.get_plugin(ep.name) is not None or manager.is_blocked(ep.name):
                continue
            try:
                module = ep.load()
            except Exception as exc:  # noqa: BLE001 - any import-time failure of third-party code
                dist = ep.dist.name if ep.dist is not None else "<unknown>"
                _load_errors.append(f"hooks {ep.name!r} of {dist} ({ep.value}) failed to import: "
                                    f"{type(exc).__name__}: {exc}")
                continue
            manager.register(module, name=ep.name)
        manager.check_pending()
        _manager = manager
    return _manager


def hook_load_errors() -> list[str]:
    """Why hooks entry points were left out (empty when all loaded); loads them first."""
    get_plugin_manager()
    return list(_load_errors)


def hook_entry_points() -> list[metadata.EntryPoint]:
    """The ``morph.hooks`` entry points to load, after MORPH_DISABLE_PLUGIN_AUTOLOAD / MORPH_PLUGINS."""
    if os.environ.get("MORPH_DISABLE_PLUGIN_AUTOLOAD", "") not in ("", "0"):
        return []
    from .registry import KINDS, allow_list

    entry_points = list(metadata.entry_points(group="morph.hooks"))
    allow = allow_list()
    if allow is None:
        return entry_points
    allowed_dists = {ep.dist.name for group in KINDS.values() for ep in metadata.entry_points(group=group)
                     if ep.dist is not None and any(item in allow for item in (ep.name, f"{_kind(group)}:{ep.name}"))}
    return [ep for ep in entry_points
            if f"hooks:{ep.name}" in allow or (ep.dist is not None and ep.dist.name in allowed_dists)]


def _kind(group: str) -> str:
    return group.rpartition(".")[2]


def reset_plugin_manager() -> None:
    global _manager
    _manager = None
