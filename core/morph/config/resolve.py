"""Layered configuration (omegaconf).

Layers, lowest first::

    core defaults (CoreConfig) < each selected plugin's Config < --config file.yaml (``extends:``)
    < CLI dotlist (``sds.cfg_scale=7.5``) < typed values (``values={"run.seed": 3}``)

Values that come from code or a command-line option (``--prompt``, ``--seed``, a batch row's
prompt and folder) enter as typed Python values through ``values``: a text is the text, never
YAML, so nothing quotes it on the way in or unquotes it on the way out. Only what a person typed
as ``KEY=VALUE`` is read as dotlist text.

Plugin sections are ``geometry``, ``renderer``, ``diffusion``, ``metric``; each has ``name``
plus the selected plugin's own fields. Only selected plugins are imported: the ``metric``
section (a run does not score) is left out when no layer mentions it and its default plugin is
not installed, so ``MORPH_PLUGINS=body,torch,sd15`` runs without a metric plugin. The schema
is struct-mode, so an unknown key or a wrong type fails here — before any model loads — with
a close-match suggestion.

Text values are literal (:mod:`morph.config.text`): never interpolated, and on the command line
a ``str`` key's value is the text after ``=``, not YAML; control characters are refused.
"""

from __future__ import annotations

import dataclasses
import difflib
import re
from pathlib import Path
from typing import Any, Iterable, Mapping

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import ConfigKeyError, OmegaConfBaseException, ValidationError
from omegaconf.nodes import EnumNode

from .checks import check_values
from .text import check_text, dotlist_layer, literal_layer, load_yaml_text, split_dotlist, unquote
from .schema import DEFAULT_PLUGINS, OPTIONAL_SECTIONS, PLUGIN_SECTIONS, CoreConfig
from ..errors import ConfigError, ControlCharacterError, PluginNotFoundError
from ..input_paths import path_problem
from ..registry import get_plugin_class, has_plugin, install_hint

__all__ = ["resolve_config", "values_layer", "load_config_file", "plugin_config", "section_config", "recorded_value", "create_plugin",
           "default_plugin", "to_yaml"]

_MAX_EXTENDS_DEPTH = 16


def load_config_file(path: str | Path, _depth: int = 0) -> DictConfig:
    """Read a YAML file; ``extends: other.yaml`` (relative to the file) is merged underneath."""
    path = Path(path)
    problem = path_problem(path)
    if problem:
        raise ConfigError(f"config file {path} {problem}; pass a YAML file with --config")
    if _depth > _MAX_EXTENDS_DEPTH:
        raise ConfigError(f"config file {path}: `extends:` chain deeper than {_MAX_EXTENDS_DEPTH} (a cycle?)")
    try:
        data = load_yaml_text(path.read_text(encoding="utf-8"), f"config file {path}")
    except ControlCharacterError:
        raise
    except Exception as exc:
        raise ConfigError(f"config file {path} is not valid YAML: {exc}") from exc
    if not isinstance(data, DictConfig):
        raise ConfigError(f"config file {path} must hold a mapping, not {type(data).__name__}")
    if any(not re.fullmatch(r"[A-Za-z_][\w.-]{0,80}", str(key))
           or (key != "extends" and not isinstance(data._get_node(key), DictConfig)) for key in data.keys()):
        # e.g. `extends: /etc/passwd`: YAML reads such a file as one long key; never echo its contents
        raise ConfigError(f"config file {path} is not a morph config: its top level must be sections such as "
                          f"`optim:` or `run:` (see `morph run --print-config`)")
    parent = data.pop("extends", None)
    if parent is None:
        return data
    parents = [parent] if isinstance(parent, str) else list(parent)
    base = OmegaConf.create()
    for item in parents:
        base = OmegaConf.merge(base, load_config_file(path.parent / str(item), _depth + 1))
    return OmegaConf.merge(base, data)


def _section_schema(kind: str, name: str) -> DictConfig:
    cls = get_plugin_class(kind, name)
    schema = OmegaConf.structured(cls.Config)
    OmegaConf.set_struct(schema, False)
    schema.name = name
    OmegaConf.set_struct(schema, True)
    return schema


def _all_keys(node: Any, prefix: str = "") -> list[str]:
    keys = []
    if isinstance(node, DictConfig):
        for key in node.keys():
            full = f"{prefix}{key}"
            keys.append(full)
            keys.extend(_all_keys(node._get_node(key), full + "."))
    return keys


def _expected(schema: DictConfig, key: str) -> str:
    """What a key takes, in words, from its schema default (e.g. "an integer, e.g. 7000")."""
    try:
        default = OmegaConf.select(schema, key)
    except OmegaConfBaseException:
        return ""
    if isinstance(default, DictConfig):
        return "a mapping of keys"
    if OmegaConf.is_list(default):
        return f"a list such as {OmegaConf.to_container(default)}"
    words = {bool: "true or false", int: "an integer", float: "a number", str: "text"}.get(type(default))
    return f"{words}, e.g. {key}={default}" if words else ""


def _choices(schema: DictConfig, key: str) -> list[str]:
    """The values of an enumerated key (its schema node is an ``EnumNode``), else ``[]``."""
    node: Any = schema
    for part in key.split(".") if key else ():
        if not isinstance(node, DictConfig) or part not in node:
            return []
        node = node._get_node(part)
    return [member.name for member in node.enum_type] if isinstance(node, EnumNode) else []


def _given(layer: DictConfig | None, key: str, scalar_said: bool = False) -> str:
    """``; the value given reads as …`` for the value ``layer`` holds at ``key`` (YAML may have made a mapping of it)."""
    if layer is None or not key:
        return ""
    try:
        value = OmegaConf.select(layer, key, default=None, throw_on_missing=False)
    except OmegaConfBaseException:
        return ""
    if isinstance(value, DictConfig):
        return (f"; the value given reads as a mapping {OmegaConf.to_container(value)!r} (YAML reads `a: b` "
                f"as one)")
    if OmegaConf.is_list(value):
        return f"; the value given reads as a list {OmegaConf.to_container(value)!r}"
    return f"; the value given is {value!r}" if value is not None and not scalar_said else ""


def _explain(exc: OmegaConfBaseException, schema: DictConfig, layer: str,
             values: DictConfig | None = None) -> ConfigError:
    key = str(getattr(exc, "full_key", None) or "")
    shown = key if len(key) <= 80 else f"{key[:40]}… ({len(key)} characters)"  # never a whole file
    if isinstance(exc, ConfigKeyError) or "not in struct" in str(exc) or "Key '" in str(exc):
        hint = difflib.get_close_matches(key, _all_keys(schema), n=1, cutoff=0.6)
        suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
        return ConfigError(f"unknown config key {shown!r} in {layer}{suggestion} "
                           f"(see `morph run --print-config` for every key)")
    choices = _choices(schema, key)
    if isinstance(exc, ValidationError) and choices:
        given = _given(values, key)
        return ConfigError(f"config key {shown!r} in {layer} takes one of {', '.join(choices)}{given}; "
                           f"use e.g. {key}={choices[0]}")
    if isinstance(exc, ValidationError):
        # omegaconf's message ends in lines of its internals (full_key, object_type): keep the first
        first = str(getattr(exc, "msg", None) or exc).strip().splitlines()[0]
        detail = "" if "Node" in first or "Config" in first else f" ({first})"
        expected = _expected(schema, key)
        return ConfigError(f"config key {shown!r} in {layer} has a value of the wrong type{detail}"
                           + _given(values, key, bool(detail)) + (f"; it takes {expected}" if expected else ""))
    first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return ConfigError(f"invalid configuration in {layer}: {first[:200]}")


def values_layer(values: Mapping[str, Any] | None, where: str = "command-line options") -> DictConfig:
    """Typed values keyed by dotted config key (``{"run.seed": 3, "run.prompt": "a captain"}``) as one layer.

    ``None`` values are left out (an option not given). Texts are checked and kept literal
    (:func:`~morph.config.text.literal_layer`); a ``Path`` becomes its text. Keys are checked when
    the layer is merged onto the schema (an unknown key is named there, with a close match).
    """
    layer = OmegaConf.create()
    for key, value in (values or {}).items():
        if value is None:
            continue
        if isinstance(value, Path):
            value = str(value)
        node = layer
        *parents, leaf = key.split(".")
        for part in parents:
            if part not in node:
                node[part] = {}
            node = node[part]
        node[leaf] = value
    return literal_layer(layer, where)


def resolve_config(config_file: str | Path | None = None, overrides: Iterable[str] = (),
                   plugins: Mapping[str, str | None] | None = None,
                   sections: Iterable[str] | None = None,
                   values: Mapping[str, Any] | None = None) -> DictConfig:
    """Resolve every layer into one struct-mode DictConfig.

    ``plugins``: shorthands such as ``{"geometry": "ictface"}`` (from ``--geom``), applied
    above the file and below the dotlist. ``sections``: the plugin sections to build (default
    all of them); ``morph score`` builds only ``metric`` and ``renderer``, so it imports no
    geometry or diffusion plugin. ``values``: typed values from code or command-line options,
    keyed by config key (:func:`values_layer`), applied last, so an option wins over
    ``KEY=VALUE``; build them from option names with :func:`morph.config.shorthands.shorthand_values`.
    """
    wanted = set(PLUGIN_SECTIONS if sections is None else sections)
    user_layers: list[tuple[str, DictConfig]] = []
    if config_file is not None:
        where = f"config file {config_file}"
        user_layers.append((where, literal_layer(load_config_file(config_file), where)))
    shorthand = {section: {"name": name} for section, name in (plugins or {}).items() if name}
    if shorthand:
        user_layers.append(("command-line options", literal_layer(OmegaConf.create(shorthand),
                                                                  "command-line options")))
    pairs = split_dotlist(list(overrides))  # values are parsed once the schema says which keys are text
    typed = values_layer(values) if values else None

    names = dict(DEFAULT_PLUGINS)
    mentioned: set[str] = set()
    for _, layer in user_layers:
        for section in PLUGIN_SECTIONS:
            if OmegaConf.select(layer, section) is not None:
                mentioned.add(section)
            value = OmegaConf.select(layer, f"{section}.name")
            if value is not None:
                names[section] = str(value)
    for key, raw in pairs:
        section = key.split(".")[0]
        if section in PLUGIN_SECTIONS:
            mentioned.add(section)
            if key == f"{section}.name":
                names[section] = check_text(unquote(raw), f"command-line overrides: {key}")
    for section in PLUGIN_SECTIONS:
        if typed is not None and section in typed:
            mentioned.add(section)
            if OmegaConf.select(typed, f"{section}.name") is not None:
                names[section] = str(typed[section].name)

    schema = OmegaConf.structured(CoreConfig)
    OmegaConf.set_struct(schema, False)
    for section, kind in PLUGIN_SECTIONS.items():
        if section not in wanted:
            continue
        if section in OPTIONAL_SECTIONS and section not in mentioned and not has_plugin(kind, names[section]):
            continue  # e.g. no metric plugin installed: a run does not need one
        schema[section] = _section_schema(kind, names[section])
    OmegaConf.set_struct(schema, True)
    user_layers.append(("command-line overrides",
                        dotlist_layer(pairs, schema, expected=lambda key: _expected(schema, key))))
    if typed is not None:
        user_layers.append(("command-line options", typed))

    resolved = schema
    for layer_name, layer in user_layers:
        try:
            resolved = OmegaConf.merge(resolved, layer)
        except OmegaConfBaseException as exc:
            raise _explain(exc, schema, layer_name, layer) from exc
    return check_values(resolved)


def section_config(config: DictConfig, section: str) -> Any:
    """One section as its typed dataclass: ``section_config(config, "run").preview_every`` is an int.

    Core sections (``run``, ``optim``, ``schedule``, ``sds``, ``camera``, ``shading``,
    ``appearance``, ``export``) become instances of their ``CoreConfig`` field types; plugin sections the
    selected plugin's ``Config`` (:func:`plugin_config`). Read values from this at the point of
    use instead of casting ``int(config.run.x)`` there.
    """
    if section in PLUGIN_SECTIONS:
        return plugin_config(config, section)
    node = config[section]
    if OmegaConf.get_type(node) in (dict, None):  # a plain DictConfig (e.g. read back from YAML)
        cls = {f.name: f.default_factory for f in dataclasses.fields(CoreConfig)}[section]
        node = OmegaConf.merge(OmegaConf.structured(cls), node)
    return OmegaConf.to_object(node)


def recorded_value(config: Any, key: str, default: Any = None) -> Any:
    """``section.key`` of a run's recorded config (its ``config.yaml`` read back), or ``default`` when absent or null.

    A recorded config is read as written, not merged with the schema as :func:`section_config`
    does: runs of older versions lack newer keys, and reading a run folder needs none of the
    plugins that made it. ``config`` may be None (a run folder without ``config.yaml``).
    """
    node = config
    for part in key.split("."):
        if node is None or not hasattr(node, "get"):
            return default
        node = node.get(part)
    return default if node is None else node


def plugin_config(config: DictConfig, section: str) -> Any:
    """The selected plugin's ``Config`` instance for one section (``name`` stripped)."""
    kind = PLUGIN_SECTIONS[section]
    if section not in config:
        raise PluginNotFoundError(
            f"this config has no {section} section: no {kind} plugin was selected or installed "
            f"(set {section}.name=…)" + install_hint(kind, DEFAULT_PLUGINS[section]))
    node = config[section]
    cls = get_plugin_class(kind, node.name)
    values = {k: v for k, v in OmegaConf.to_container(node, resolve=True).items() if k != "name"}
    fields = {f.name for f in dataclasses.fields(cls.Config)}
    return cls.Config(**{k: v for k, v in values.items() if k in fields})


def create_plugin(config: DictConfig, section: str) -> Any:
    """Instantiate the plugin selected in ``config[section]`` with its typed config."""
    typed = plugin_config(config, section)
    return get_plugin_class(PLUGIN_SECTIONS[section], config[section].name)(typed)


def default_plugin(section: str, name: str, settings: Mapping[str, Any] | None = None) -> Any:
    """The plugin ``name`` of ``section`` built from its ``Config`` defaults, ``settings`` (field -> value) on top.

    For code without a run config: benchmarks, ``morph prior info``, a run folder whose
    config names another plugin. Everything else builds plugins with :func:`create_plugin`.
    """
    cls = get_plugin_class(PLUGIN_SECTIONS[section], name)
    return cls(cls.Config(**dict(settings or {})))


def to_yaml(config: DictConfig) -> str:
    """The resolved config as YAML, every text value literal (read it back with ``load_config_file``)."""
    return OmegaConf.to_yaml(config, resolve=True)
