"""Plugin discovery from entry-point metadata, lazy import of the selected plugin.

Listing reads distribution metadata only — no plugin module (and so no torch-heavy code) is
imported until a plugin is selected. A plugin that fails to import is reported with its error
and breaks nothing else.

Environment:
    MORPH_PLUGINS: comma-separated allow-list of plugin names (``name`` or ``kind:name``);
        when set, other entry points are ignored.
    MORPH_DISABLE_PLUGIN_AUTOLOAD=1: ignore entry points entirely; only plugins registered in
        code with :func:`register_plugin` exist (for tests and embedding).
"""

from __future__ import annotations

import difflib
import importlib
import os
from dataclasses import dataclass, field
from importlib import metadata

from .errors import DuplicatePluginError, PluginError, PluginImportError, PluginNotFoundError

__all__ = [
    "KINDS",
    "PluginInfo",
    "list_plugins",
    "get_plugin_class",
    "register_plugin",
    "unregister_plugin",
    "closest_match",
]

#: plugin kind -> entry-point group
KINDS: dict[str, str] = {
    "geometry": "morph.geometry",
    "renderer": "morph.renderer",
    "diffusion": "morph.diffusion",
    "metric": "morph.metric",
}

_registered: dict[tuple[str, str], type] = {}
_loaded: dict[tuple[str, str], type] = {}


@dataclass
class PluginInfo:
    """One plugin as seen from metadata (``status`` is filled by ``list_plugins(check=True)``)."""

    kind: str
    name: str
    target: str  # "module:Class"
    distribution: str
    version: str
    status: str = "not checked"  # "ok" | "error" | "not checked"
    error: str = ""
    description: str = ""
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in
                ("kind", "name", "target", "distribution", "version", "status", "error", "description")}


def _allow_list() -> set[str] | None:
    raw = os.environ.get("MORPH_PLUGINS", "").strip()
    return {item.strip() for item in raw.split(",") if item.strip()} if raw else None


def _allowed(kind: str, name: str, allow: set[str] | None) -> bool:
    return allow is None or name in allow or f"{kind}:{name}" in allow


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise PluginError(f"unknown plugin kind {kind!r}; kinds are {', '.join(KINDS)}")


def _discover(kind: str) -> dict[str, PluginInfo]:
    """All plugins of one kind from metadata; raises on duplicate names across distributions."""
    found: dict[str, PluginInfo] = {}
    allow = _allow_list()
    if os.environ.get("MORPH_DISABLE_PLUGIN_AUTOLOAD", "") not in ("", "0"):
        entry_points = []
    else:
        entry_points = metadata.entry_points(group=KINDS[kind])
    for ep in entry_points:
        if not _allowed(kind, ep.name, allow):
            continue
        dist = ep.dist.name if ep.dist is not None else "<unknown>"
        version = ep.dist.version if ep.dist is not None else ""
        if ep.name in found:
            if found[ep.name].distribution == dist and found[ep.name].target == ep.value:
                continue  # the same distribution seen twice on sys.path
            raise DuplicatePluginError(
                f"{kind} plugin {ep.name!r} is registered by two distributions: "
                f"{found[ep.name].distribution} ({found[ep.name].target}) and {dist} ({ep.value}); "
                f"uninstall one of them or restrict with MORPH_PLUGINS")
        found[ep.name] = PluginInfo(kind, ep.name, ep.value, dist, version)
    for (k, name), cls in _registered.items():
        if k == kind and _allowed(kind, name, allow):
            found[name] = PluginInfo(kind, name, f"{cls.__module__}:{cls.__qualname__}",
                                     "<registered in code>", "", description=getattr(cls, "description", ""))
    return found


def register_plugin(kind: str, plugin_class: type, name: str | None = None) -> None:
    """Register a plugin class in code (tests, notebooks); it shadows an entry point of that name."""
    _check_kind(kind)
    key = (kind, name or plugin_class.name)
    _registered[key] = plugin_class
    _loaded.pop(key, None)


def unregister_plugin(kind: str, name: str) -> None:
    _registered.pop((kind, name), None)
    _loaded.pop((kind, name), None)


def closest_match(name: str, candidates) -> str | None:
    matches = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.5)
    return matches[0] if matches else None


def _import_target(info: PluginInfo) -> type:
    module_name, _, attr = info.target.partition(":")
    try:
        obj = importlib.import_module(module_name)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except Exception as exc:  # noqa: BLE001 - any import-time failure of third-party code
        raise PluginImportError(
            f"{info.kind} plugin {info.name!r} from {info.distribution} failed to import "
            f"({info.target}): {type(exc).__name__}: {exc}") from exc
    return obj


def get_plugin_class(kind: str, name: str) -> type:
    """Import and return the class of one plugin (cached)."""
    _check_kind(kind)
    if (kind, name) in _loaded:
        return _loaded[(kind, name)]
    if (kind, name) in _registered and _allowed(kind, name, _allow_list()):
        cls = _registered[(kind, name)]
    else:
        found = _discover(kind)
        if name not in found:
            installed = ", ".join(sorted(found)) or "none"
            hint = closest_match(name, found)
            raise PluginNotFoundError(
                f"no {kind} plugin named {name!r}; installed: {installed}"
                + (f". Did you mean {hint!r}?" if hint else ""))
        cls = _import_target(found[name])
    _validate_class(kind, name, cls)
    _loaded[(kind, name)] = cls
    return cls


def _validate_class(kind: str, name: str, cls: type) -> None:
    from .protocols import API_VERSION

    missing = [a for a in ("name", "api_version", "description", "Config") if not hasattr(cls, a)]
    if missing:
        raise PluginError(f"{kind} plugin {name!r} ({cls!r}) lacks class attributes {missing}")
    if cls.api_version != API_VERSION:
        raise PluginError(f"{kind} plugin {name!r} targets morph API {cls.api_version}, "
                          f"this morph speaks API {API_VERSION}; upgrade the plugin or morph")


def list_plugins(kind: str | None = None, check: bool = False) -> list[PluginInfo]:
    """Installed plugins, sorted by kind and name. ``check`` imports each to report its status."""
    kinds = [kind] if kind else list(KINDS)
    infos: list[PluginInfo] = []
    for k in kinds:
        _check_kind(k)
        for info in _discover(k).values():
            if check:
                try:
                    cls = get_plugin_class(k, info.name)
                    info.status, info.description = "ok", getattr(cls, "description", "")
                except PluginError as exc:
                    info.status, info.error = "error", str(exc)
            infos.append(info)
    return sorted(infos, key=lambda i: (list(KINDS).index(i.kind), i.name))
