"""Turntable views and contact sheet: front, left, back, right; albedo·shading above, shading alone below.

Used by ``morph render RUN``, run previews and metric scoring ("color" and "shape" renders of
thesis §5.2). The cameras are fixed (:data:`TURNTABLE_AZIMUTHS`) and the light sits at each
camera, so sheets of two runs compare pixel by pixel. Two projections:

* ``"perspective"`` (turntables, previews, ``morph score``'s default): fov 30°, elevation 10°,
  the object spanning about 87 % of the image.
* ``"orthographic"`` (the thesis' evaluation views, Fig. 5.1/5.2; ``morph eval``'s default):
  parallel projection at elevation 0 framing the object's bounding box (the normalised unit
  cube) with the margin :data:`ORTHO_MARGIN`: the box's longest side spans 1 / 1.1 ≈ 91 % of
  the image side in every view.
"""

from __future__ import annotations

import numpy as np
import torch
from PIL import Image

from ..protocols import Renderer
from ..types import Cameras, MeshTopology
from ..errors import ConfigError
from .cameras import ndc_focal, orbit_cameras, orthographic_cameras
from .pipeline import Albedo, render_views

__all__ = ["TURNTABLE_AZIMUTHS", "PROJECTIONS", "ORTHO_MARGIN", "turntable_cameras", "turntable_views",
           "turntable_sheet"]

#: morph azimuths of the front, left, back and right views (the object faces −y)
TURNTABLE_AZIMUTHS = (0.0, 90.0, 180.0, 270.0)
_FOV_DEG, _ELEVATION_DEG, _MARGIN = 30.0, 10.0, 1.15
#: the turntable projections; "orthographic" is the thesis' evaluation view
PROJECTIONS = ("perspective", "orthographic")
#: orthographic views: image half-height = 0.5 · margin normalised units (the bounding box's longest side is 1)
ORTHO_MARGIN = 1.1
#: orthographic views: where the eye and the camera light sit (the image does not depend on it)
_ORTHO_DISTANCE = 2.5


def turntable_cameras(projection: str = "perspective") -> Cameras:
    """The four fixed turntable cameras (normalised object coordinates) of a projection in :data:`PROJECTIONS`."""
    if projection == "orthographic":
        return orthographic_cameras(list(TURNTABLE_AZIMUTHS), 0.0, 0.5 * ORTHO_MARGIN, _ORTHO_DISTANCE)
    if projection != "perspective":
        raise ConfigError(f"projection {projection!r} is not one of {', '.join(PROJECTIONS)}; use "
                          f"orthographic (the thesis' evaluation views) or perspective")
    distance = 0.5 * float(ndc_focal(torch.tensor(_FOV_DEG))) * _MARGIN
    return orbit_cameras(list(TURNTABLE_AZIMUTHS), _ELEVATION_DEG, _FOV_DEG, distance)


@torch.no_grad()
def turntable_views(verts_world: torch.Tensor, topology: MeshTopology, renderer: Renderer,
                    albedo: Albedo = None, size: int = 256, background: float = 1.0,
                    projection: str = "perspective") -> tuple[torch.Tensor, torch.Tensor]:
    """(color [4, 3, size, size], shape [4, 3, size, size]) in [0, 1], on a plain background.

    ``albedo`` takes any form ``render_views`` accepts (field, per-vertex colours, textures);
    color = albedo × shading, shape = shading alone (textureless).
    """
    cameras = turntable_cameras(projection)
    common = dict(topology=topology, cameras=cameras, renderer=renderer, resolution=(size, size),
                  background=background)
    color = render_views(verts_world, albedo=albedo, **common).rgb
    shape = render_views(verts_world, textureless=True, **common).rgb
    return color.clamp(0, 1), shape.clamp(0, 1)


def turntable_sheet(verts_world: torch.Tensor, topology: MeshTopology, renderer: Renderer,
                    albedo: Albedo = None, size: int = 256) -> Image.Image:
    """A 4 × 2 contact sheet (RGB, 4·size × 2·size): columns front, left, back, right."""
    color, shape = turntable_views(verts_world, topology, renderer, albedo, size)
    rows = [torch.cat(list(views), dim=2) for views in (color, shape)]  # [3, size, 4·size] each
    sheet = torch.cat(rows, dim=1).permute(1, 2, 0).cpu().numpy()
    return Image.fromarray((sheet * 255).round().astype(np.uint8))
