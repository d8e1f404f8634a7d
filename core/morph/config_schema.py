"""The core configuration schema: lowest layer of every resolved config."""

from __future__ import annotations

from dataclasses import dataclass, field

from .render.config import CameraConfig, FieldConfig, ShadingConfig
from .run.config import OptimConfig, RunConfig, ScheduleConfig
from .sds.config import SDSConfig

__all__ = ["CoreConfig", "PLUGIN_SECTIONS", "DEFAULT_PLUGINS"]

#: config section -> registry kind
PLUGIN_SECTIONS = {"geometry": "geometry", "renderer": "renderer", "diffusion": "diffusion", "metric": "metric"}
DEFAULT_PLUGINS = {"geometry": "body", "renderer": "torch", "diffusion": "mvdream", "metric": "mvclip"}


@dataclass
class CoreConfig:
    run: RunConfig = field(default_factory=RunConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    sds: SDSConfig = field(default_factory=SDSConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    shading: ShadingConfig = field(default_factory=ShadingConfig)
    appearance: FieldConfig = field(default_factory=FieldConfig)
