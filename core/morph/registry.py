"""Plugin discovery from entry-point metadata, lazy import of the selected plugin.

Listing reads distribution metadata only — no plugin module (and so no torch-heavy code) is
imported until a plugin is selected. A plugin that fails to import is reported with its error
and breaks nothing else; so is a name that two distributions register (both are listed, and only
choosing that name fails, with ``DuplicatePluginError`` naming both).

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
    "allow_list",
    "has_plugin",
]

#: plugin kind -> entry-point group
KINDS: dict[str, str] = {
    "geometry": "morph.geometry",
    "renderer": "morph.renderer",
    "diffusion": "morph.diffusion",
    "metric": "morph.metric",
}

#: where the plugins this repository publishes come from (names only, for install hints: the core
#: imports no plugin)
FIRST_PARTY: dict[tuple[str, str], tuple[str, str]] = {
    ("geometry", "body"): ("morph-body", "plugins/morph-body"),
    ("geometry", "ictface"): ("morph-ictface", "plugins/morph-ictface"),
    ("renderer", "torch"): ("morph-renderers", "plugins/morph-renderers"),
    ("renderer", "moderngl"): ("morph-renderers", "plugins/morph-renderers"),
    ("diffusion", "sd15"): ("morph-diffusion", "plugins/morph-diffusion"),
    ("diffusion", "lora"): ("morph-diffusion", "plugins/morph-diffusion"),
    ("diffusion", "mvdream"): ("morph-diffusion", "plugins/morph-diffusion"),
    ("metric", "mvclip"): ("morph-metrics", "plugins/morph-metrics"),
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


def allow_list() -> set[str] | None:
    """The names in MORPH_PLUGINS (``name`` or ``kind:name``), or None when it is unset."""
    raw = os.environ.get("MORPH_PLUGINS", "").strip()
    return {item.strip() for item in raw.split(",") if item.strip()} if raw else None


def _allowed(kind: str, name: str, allow: set[str] | None) -> bool:
    return allow is None or name in allow or f"{kind}:{name}" in allow


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise PluginError(f"unknown plugin kind {kind!r}; kinds are {', '.join(KINDS)}")


def _discover(kind: str) -> dict[str, PluginInfo]:
    """All plugins of one kind by name (a name several distributions register: the first, marked duplicate)."""
    found: dict[str, PluginInfo] = {}
    for info in _entries(kind):
        found.setdefault(info.name, info)
    return found


def _entries(kind: str) -> list[PluginInfo]:
    """Every plugin of one kind from metadata, a name registered by several distributions once per
    distribution (each marked with the duplication as its error); code registrations shadow them."""
    found: list[PluginInfo] = []
    allow = allow_list()
    if os.environ.get("MORPH_DISABLE_PLUGIN_AUTOLOAD", "") not in ("", "0"):
        entry_points = []
    else:
        entry_points = metadata.entry_points(group=KINDS[kind])
    for ep in entry_points:
        if not _allowed(kind, ep.name, allow):
            continue
        dist = ep.dist.name if ep.dist is not None else "<unknown>"
        version = ep.dist.version if ep.dist is not None else ""
        if any((info.name, info.distribution, info.target) == (ep.name, dist, ep.value) for info in found):
            continue  # the same distribution seen twice on sys.path
        found.append(PluginInfo(kind, ep.name, ep.value, dist, version))
    for (k, name), cls in _registered.items():
        if k == kind and _allowed(kind, name, allow):
            found = [info for info in found if info.name != name]
            found.append(PluginInfo(kind, name, f"{cls.__module__}:{cls.__qualname__}",
                                    "<registered in code>", "", description=getattr(cls, "description", "")))
    _mark_duplicates(kind, found)
    return found


def _mark_duplicates(kind: str, infos: list[PluginInfo]) -> None:
    """A name several distributions register cannot be chosen: each of them carries the error."""
    by_name: dict[str, list[PluginInfo]] = {}
    for info in infos:
        by_name.setdefault(info.name, []).append(info)
    for name, rivals in by_name.items():
        if len(rivals) < 2:
            continue
        ordered = sorted(rivals, key=lambda info: info.distribution)
        listed = " and ".join(f"{info.distribution} ({info.target})" for info in ordered)
        uninstall = " or ".join(f"pip uninstall {info.distribution}" for info in ordered)
        message = (f"{kind} plugin {name!r} is registered by {len(rivals)} distributions: {listed}; "
                   f"keep one ({uninstall})")
        for info in rivals:
            info.status, info.error, info.extra["duplicate"] = "error", message, True


def has_plugin(kind: str, name: str) -> bool:
    """Whether a plugin of that name is installed and allowed (metadata only; nothing imported)."""
    _check_kind(kind)
    return name in _discover(kind)


def register_plugin(kind: str, plugin_class: type, name: str | None = None) -> None:
    """Register a plugin class in code (tests, notebooks); it shadows an entry point of that name."""
    _check_kind(kind)
    key = (kind, name or plugin_class.name)
    _registered[key] = plugin_class
    _loaded.pop(key, None)


def unregister_plugin(kind: str, name: str) -> None:
    _registered.pop((kind, name), None)
    _loaded.pop((kind, name), None)


#: difflib similarity from which a name counts as a typo of another ("torc"/"torch" 0.89, "sd21"/"sd15" 0.75)
CLOSE_MATCH_CUTOFF = 0.8


def closest_match(name: str, candidates) -> str | None:
    """The candidate ``name`` is most likely a typo of, or None: only close matches are suggested.

    Close: difflib similarity of at least :data:`CLOSE_MATCH_CUTOFF` (case-insensitive), or the
    one candidate that starts with ``name`` ("sd" -> "sd15"). A different model's name
    ("pytorch3d", "sd21") gets no suggestion rather than a wrong one.
    """
    candidates = sorted(set(candidates))
    lowered = {c.lower(): c for c in candidates}
    key = name.strip().lower()
    matches = difflib.get_close_matches(key, list(lowered), n=1, cutoff=CLOSE_MATCH_CUTOFF)
    if matches:
        return lowered[matches[0]]
    prefixed = [c for c in candidates if len(key) >= 2 and c.lower().startswith(key)]
    return prefixed[0] if len(prefixed) == 1 else None


def install_hint(kind: str, name: str) -> str:
    """``"; …"``: why a plugin is missing (MORPH_PLUGINS excludes it) or which package provides it."""
    allow = allow_list()
    if allow is not None and any(ep.name == name for ep in metadata.entry_points(group=KINDS[kind])):
        return (f"; it is installed but MORPH_PLUGINS={os.environ['MORPH_PLUGINS']!r} leaves it out "
                f"(add {name!r} to MORPH_PLUGINS or unset it)")
    if (kind, name) in FIRST_PARTY:
        distribution, folder = FIRST_PARTY[(kind, name)]
        return f"; it comes with {distribution}: pip install {distribution} (from a checkout: pip install -e {folder})"
    return ""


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
    if (kind, name) in _loaded and _allowed(kind, name, allow_list()):  # MORPH_PLUGINS may change
        return _loaded[(kind, name)]
    if (kind, name) in _registered and _allowed(kind, name, allow_list()):
        cls = _registered[(kind, name)]
    else:
        found = _discover(kind)
        if name not in found:
            installed = ", ".join(sorted(found)) or "none"
            hint = closest_match(name, found)
            raise PluginNotFoundError(
                f"no {kind} plugin named {name!r}; installed: {installed}"
                + (f". Did you mean {hint!r}?" if hint else "") + install_hint(kind, name))
        if found[name].extra.get("duplicate"):
            raise DuplicatePluginError(found[name].error)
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
        for info in _entries(k):
            if check and not info.extra.get("duplicate"):
                try:
                    cls = get_plugin_class(k, info.name)
                    info.status, info.description = "ok", getattr(cls, "description", "")
                except PluginError as exc:
                    info.status, info.error = "error", str(exc)
            infos.append(info)
    return sorted(infos, key=lambda i: (list(KINDS).index(i.kind), i.name, i.distribution))
