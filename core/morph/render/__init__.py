"""The rendering path shared by every renderer: cameras, barycentrics, antialiasing, shading, field, baking.

A renderer plugin only rasterizes (triangle id and depth per pixel). Everything differentiable
happens here, once, in torch: perspective-correct barycentrics from the clip-space vertices
(:mod:`.barycentrics`), attribute interpolation (:mod:`.interpolate`), silhouette-edge
antialiasing (:mod:`.antialias`), Lambertian shading (:mod:`.shading`), the hash-grid albedo
field and background (:mod:`.field`), composed by :func:`render_views` (:mod:`.pipeline`).

Names are imported lazily so that importing the configuration does not import torch.
"""

from __future__ import annotations

from ..lazy import attach
from .config import CameraConfig, FieldConfig, ShadingConfig

_EXPORTS = {
    **{name: "morph.render.cameras" for name in (
        "sample_cameras", "orbit_cameras", "orthographic_cameras", "normalization", "normalize_vertices",
        "project_to_clip")},
    **{name: "morph.render.pipeline" for name in ("render_views", "RenderedViews")},
    "TextureAlbedo": "morph.render.texture",
    **{name: "morph.render.field" for name in ("AlbedoField", "BackgroundField")},
    "PartAlbedoField": "morph.render.part_field",
    **{name: "morph.render.shading" for name in ("PointLights", "ViewConditions", "sample_view_conditions")},
    "HashGridEncoding": "morph.render.hashgrid",
    "bake_textures": "morph.render.bake",
    **{name: "morph.render.turntable" for name in ("turntable_sheet", "turntable_views")},
    **{name: "morph.render.meshes" for name in ("icosphere", "probe_mesh")},
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS, eager=("CameraConfig", "FieldConfig", "ShadingConfig"))
