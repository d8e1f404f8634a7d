"""The config of a run, resolved from its layers: ``resolve_config`` and ``section_config``.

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

This module composes; the mechanism it uses is :mod:`morph.config`'s, a room below the sections
(``morph.render.config``, ``morph.sds.config``, :mod:`morph.run.config`) so that they can declare
their fields with it: text values are literal (:mod:`morph.config.text`: never interpolated, and
on the command line a ``str`` key's value is the text after ``=``, not YAML; control characters
are refused), files are read by :mod:`morph.config.files`, ranges checked by
:mod:`morph.config.checks`, plugin sections built by :mod:`morph.config.sections`. Here live
what needs every section at once: the schema (:class:`~morph.run.config.CoreConfig`), the
rules that tie sections together (:func:`check_values`) and the typed read of a section.
"""

from __future__ import annotations

import dataclasses
import difflib
from pathlib import Path
from typing import Any, Iterable, Mapping

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import ConfigKeyError, OmegaConfBaseException, ValidationError
from omegaconf.nodes import EnumNode

from ..config.checks import check_ranges
from ..config.files import load_config_file
from ..config.sections import DEFAULT_PLUGINS, OPTIONAL_SECTIONS, PLUGIN_SECTIONS, plugin_config
from ..config.text import check_text, dotlist_layer, literal_layer, split_dotlist, unquote, values_layer
from ..config.wear import WearConfig
from ..errors import ConfigError
from ..registry import get_plugin_class, has_plugin
from .config import CoreConfig

__all__ = ["resolve_config", "section_config", "check_values"]


def _section_schema(kind: str, name: str) -> DictConfig:
    cls = get_plugin_class(kind, name)
    schema = OmegaConf.structured(cls.Config)
    OmegaConf.set_struct(schema, False)
    schema.name = name
    if kind == "geometry":  # the layer keys every prior has (morph.config.wear): the run dresses any prior
        layer_keys = OmegaConf.structured(WearConfig)
        for key in layer_keys.keys():
            if key not in schema:
                schema[key] = layer_keys._get_node(key)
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


def resolve_config(config_file: str | Path | None = None, overrides: Iterable[str] = (),
                   plugins: Mapping[str, str | None] | None = None,
                   sections: Iterable[str] | None = None,
                   values: Mapping[str, Any] | None = None) -> DictConfig:
    """Resolve every layer into one struct-mode DictConfig.

    ``plugins``: shorthands such as ``{"geometry": "ictface"}`` (from ``--geom``), applied
    above the file and below the dotlist. ``sections``: the plugin sections to build (default
    all of them); ``morph score`` builds only ``metric`` and ``renderer``, so it imports no
    geometry or diffusion plugin. ``values``: typed values from code or command-line options,
    keyed by config key (:func:`morph.config.text.values_layer`), applied last, so an option wins over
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
    selected plugin's ``Config`` (:func:`morph.config.plugin_config`). Read values from this at the point of
    use instead of casting ``int(config.run.x)`` there.
    """
    if section in PLUGIN_SECTIONS:
        return plugin_config(config, section)
    node = config[section]
    if OmegaConf.get_type(node) in (dict, None):  # a plain DictConfig (e.g. read back from YAML)
        cls = {f.name: f.default_factory for f in dataclasses.fields(CoreConfig)}[section]
        node = OmegaConf.merge(OmegaConf.structured(cls), node)
    return OmegaConf.to_object(node)


def check_values(config: DictConfig) -> DictConfig:
    """Raise ``ConfigError`` for the first value a run cannot use; returns ``config``.

    Every entry point runs this (through :func:`resolve_config`) before any model loads or folder
    exists: the declared ranges of every section (:func:`morph.config.checks.check_ranges`), then
    the rules that read more than one key.
    """
    check_ranges(config)
    _check_prompting(config)
    _check_view_groups(config)
    return config


def _check_view_groups(config: DictConfig) -> None:
    """camera.num_views must be whole groups of camera.views_per_group (``sample_cameras``' rule)."""
    camera = section_config(config, "camera")
    views, group = camera.num_views, camera.views_per_group
    if group < 1:
        raise ConfigError(f"camera.views_per_group must be >= 1; got {group}")
    group = min(views, group)
    if views % group:
        raise ConfigError(f"camera.num_views={views} is not a whole number of camera.views_per_group={group} "
                          f"view groups; use a multiple of {group}")


def _check_prompting(config: DictConfig) -> None:
    """run.prompt_template must keep {prompt}; sds.view_dependent_prompting is auto/true/false."""
    from .prompts import templated_prompt, wants_view_prompts

    template = section_config(config, "run").prompt_template
    if template:
        templated_prompt(str(template), "", key="run.prompt_template")
    wants_view_prompts(section_config(config, "sds").view_dependent_prompting, 1)
