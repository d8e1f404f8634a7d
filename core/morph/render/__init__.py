"""The rendering path shared by every renderer: cameras, barycentrics, antialiasing, shading, field, baking."""

from .config import CameraConfig, FieldConfig, ShadingConfig

__all__ = ["CameraConfig", "FieldConfig", "ShadingConfig"]
