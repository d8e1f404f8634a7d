"""Broadcast hooks (pluggy), group ``morph.hooks``.

Plugins implement them with ``@morph.hookimpl``; distributions register a module or object
under the ``morph.hooks`` entry-point group. ``check_pending()`` makes a misspelled hook fail.
"""

from __future__ import annotations

import os
from typing import Any

import pluggy

__all__ = ["hookspec", "hookimpl", "HookSpecs", "get_plugin_manager", "reset_plugin_manager"]

hookspec = pluggy.HookspecMarker("morph")
hookimpl = pluggy.HookimplMarker("morph")


class HookSpecs:
    @hookspec
    def morph_register_commands(self, app: Any) -> None:
        """Add Typer commands or sub-apps to the ``morph`` CLI (``app`` is a ``typer.Typer``)."""

    @hookspec
    def morph_on_step(self, step: int, record: dict) -> None:
        """Called after every optimisation step with the step's log record."""

    @hookspec(firstresult=True)
    def morph_resolve_weights(self, kind: str, name: str, config: Any) -> str | None:
        """Return a local path of weights for a plugin, or None to let it resolve them itself."""


_manager: pluggy.PluginManager | None = None


def get_plugin_manager() -> pluggy.PluginManager:
    global _manager
    if _manager is None:
        manager = pluggy.PluginManager("morph")
        manager.add_hookspecs(HookSpecs)
        if os.environ.get("MORPH_DISABLE_PLUGIN_AUTOLOAD", "") in ("", "0"):
            manager.load_setuptools_entrypoints("morph.hooks")
        manager.check_pending()
        _manager = manager
    return _manager


def reset_plugin_manager() -> None:
    global _manager
    _manager = None
