"""A config's sections: which ones select a plugin, each section's dataclass, a plugin built from its section.

The core sections (``run``, ``optim``, ``camera`` …) are declared beside the code they configure
and composed into one run config above this room (:class:`morph.run.config.CoreConfig`,
:func:`morph.run.resolve_config`); this module needs none of them. A resolved config carries
each section's dataclass on its node (omegaconf's structured configs), which is how
:func:`section_classes` finds the classes whose fields the range checks and ``--describe`` read.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

from omegaconf import DictConfig, OmegaConf

from ..errors import PluginNotFoundError
from ..registry import get_plugin_class, install_hint

__all__ = ["PLUGIN_SECTIONS", "DEFAULT_PLUGINS", "OPTIONAL_SECTIONS", "section_classes", "plugin_config",
           "create_plugin", "default_plugin"]

#: config section -> registry kind
PLUGIN_SECTIONS = {"geometry": "geometry", "renderer": "renderer", "diffusion": "diffusion", "metric": "metric"}
DEFAULT_PLUGINS = {"geometry": "body", "renderer": "torch", "diffusion": "mvdream", "metric": "mvclip"}
#: sections a run does not need (only scoring does): left out of the config when no layer sets
#: any of their keys and their default plugin is not installed, so a run needs only the plugins it uses
OPTIONAL_SECTIONS = ("metric",)


def section_classes(config: DictConfig) -> dict[str, type]:
    """section -> its dataclass, for each section of a resolved config that has one.

    The core sections give their own dataclass (``RunConfig`` …), a plugin section its plugin's
    ``Config``. A config read back from YAML has lost its classes and gives ``{}``.
    """
    classes = {}
    for section in config.keys():
        cls = OmegaConf.get_type(config, str(section))
        if isinstance(cls, type) and dataclasses.is_dataclass(cls):
            classes[str(section)] = cls
    return classes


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
