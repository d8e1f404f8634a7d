"""Configuration of cameras, shading and the appearance field (sections ``camera``, ``shading``, ``appearance``)."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["CameraConfig", "ShadingConfig", "FieldConfig"]


@dataclass
class CameraConfig:
    num_views: int = 4
    fov_deg: list[float] = field(default_factory=lambda: [15.0, 60.0])
    elevation_deg: list[float] = field(default_factory=lambda: [0.0, 30.0])
    distance_factor: list[float] = field(default_factory=lambda: [1.0, 1.2])
    # distance = object_radius · ndc_focal(fov) · factor: the normalised object's longest side
    # is 1, so with radius 0.5 it spans about 1 / factor of the image (as MVDream frames objects)
    object_radius: float = 0.5


@dataclass
class ShadingConfig:
    ambient: float = 0.3
    diffuse: float = 0.7
    textureless_probability: float = 0.5
    random_background_probability: float = 0.5
    light_jitter: float = 0.3  # point light = camera position + N(0, jitter²) in object units
    cull_backfaces: bool = True


@dataclass
class FieldConfig:
    levels: int = 16
    features_per_level: int = 2
    base_resolution: int = 16
    per_level_scale: float = 1.447
    log2_table_size: int = 19
    hidden: int = 64
    background_sh_degree: int = 4
    # let the albedo's gradient w.r.t. the query points move the surface (as tinycudann-based
    # pipelines do); False detaches the points, which also makes the CPU backward faster
    position_gradient: bool = True
