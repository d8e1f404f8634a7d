"""The core configuration schema: lowest layer of every resolved config."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from ..render.config import CameraConfig, FieldConfig, ShadingConfig
from ..run.config import ExportConfig, OptimConfig, RunConfig, ScheduleConfig
from ..sds.config import SDSConfig

__all__ = ["CoreConfig", "PLUGIN_SECTIONS", "DEFAULT_PLUGINS", "OPTIONAL_SECTIONS", "section_classes"]

#: config section -> registry kind
PLUGIN_SECTIONS = {"geometry": "geometry", "renderer": "renderer", "diffusion": "diffusion", "metric": "metric"}
DEFAULT_PLUGINS = {"geometry": "body", "renderer": "torch", "diffusion": "mvdream", "metric": "mvclip"}
#: sections a run does not need (only scoring does): left out of the config when no layer sets
#: any of their keys and their default plugin is not installed, so a run needs only the plugins it uses
OPTIONAL_SECTIONS = ("metric",)


@dataclass
class CoreConfig:
    run: RunConfig = field(default_factory=RunConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    sds: SDSConfig = field(default_factory=SDSConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    shading: ShadingConfig = field(default_factory=ShadingConfig)
    appearance: FieldConfig = field(default_factory=FieldConfig)
    export: ExportConfig = field(default_factory=ExportConfig)


def section_classes(config: Any) -> dict[str, type]:
    """section -> its dataclass for a resolved config: ``CoreConfig``'s, and each selected plugin's ``Config``."""
    from ..registry import get_plugin_class

    classes = {f.name: f.default_factory for f in dataclasses.fields(CoreConfig)}
    classes = {name: factory for name, factory in classes.items() if isinstance(factory, type)}
    for section, kind in PLUGIN_SECTIONS.items():
        if section in config and config[section].get("name"):
            classes[section] = get_plugin_class(kind, str(config[section].name)).Config
    return classes
