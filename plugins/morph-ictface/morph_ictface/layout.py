"""The published layout of ICT Face Model Light: submeshes, special vertices, and its frame.

The ICT-FaceKit README documents the model as 17 submeshes, each a contiguous range of vertex
indices and of polygon indices in ``generic_neutral_mesh.obj`` (26,719 vertices, 26,384
polygons). Those ranges are the only way to tell the submeshes apart (the OBJ has no groups, and
its 12 ``usemtl`` materials cut across them), so they are written down here once.

Frame: ICT is y-up, the face looks toward +z, units are centimetres. morph's world is z-up,
metres, the face looking toward −y. The conversion is a +90° rotation about x then a scale:

    (x, y, z)_world = 0.01 · R · (x, y, z)_ict,   R = [[1, 0, 0], [0, 0, −1], [0, 1, 0]]

i.e. x_world = x_ict, y_world = −z_ict, z_world = y_ict. det R = +1 (a proper rotation), so the
polygon winding stays counter-clockwise seen from outside and normals keep pointing outward;
+x stays the subject's left. The origin is ICT's own (inside the head); no translation is added.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morph.errors import ConfigError

__all__ = ["Submesh", "SUBMESHES", "DEFAULT_SUBMESHES", "FACE_AND_HEAD", "ALL", "NUM_VERTICES", "NUM_POLYGONS",
           "NOSE_TIP", "ICT_TO_WORLD_ROTATION", "CENTIMETRES_TO_METRES", "ict_to_world",
           "world_to_ict", "resolve_submeshes"]


@dataclass(frozen=True)
class Submesh:
    """One published submesh: vertices [vertex_start, vertex_stop), polygons likewise."""

    name: str
    vertex_start: int
    vertex_stop: int
    polygon_start: int
    polygon_stop: int


# (name, first vertex, last vertex, first polygon, last polygon), inclusive, as published.
_TABLE = (
    ("face", 0, 9408, 0, 9229),
    ("head_neck", 9409, 11247, 9230, 11143),
    ("mouth_socket", 11248, 13293, 11144, 13225),
    ("eye_socket_left", 13294, 13677, 13226, 13629),
    ("eye_socket_right", 13678, 14061, 13630, 14033),
    ("gums_tongue", 14062, 17038, 14034, 17005),
    ("teeth", 17039, 21450, 17006, 21495),
    ("eyeball_left", 21451, 23020, 21496, 23093),
    ("eyeball_right", 23021, 24590, 23094, 24691),
    ("lacrimal_fluid_left", 24591, 24794, 24692, 24854),
    ("lacrimal_fluid_right", 24795, 24998, 24855, 25017),
    ("eye_blend_left", 24999, 25022, 25018, 25032),
    ("eye_blend_right", 25023, 25046, 25033, 25047),
    ("eye_occlusion_left", 25047, 25198, 25048, 25175),
    ("eye_occlusion_right", 25199, 25350, 25176, 25303),
    ("eyelashes_left", 25351, 26034, 25304, 25843),
    ("eyelashes_right", 26035, 26718, 25844, 26383),
)

SUBMESHES: dict[str, Submesh] = {row[0]: Submesh(row[0], row[1], row[2] + 1, row[3], row[4] + 1)
                                 for row in _TABLE}
#: face + head/neck: the all-quad prefix of 11,248 vertices and 11,144 quads (one connected
#: surface, open at the neck, eyes and mouth: with back-face culling the background shows
#: through the eyes, and through the mouth once it opens).
FACE_AND_HEAD = ("face", "head_neck")
#: The default selection: the face closed as the thesis renders it — eyeballs in the eye
#: openings, and the mouth interior (socket, gums and tongue, teeth) behind the lips, so no
#: background shows inside the face at any expression. 23,823 vertices, 23,336 quads and 548
#: triangles, UDIM tiles 1001–1004. Lashes and the transparent overlays (lacrimal fluid, eye
#: blend, eye occlusion) are left out: they need alpha blending, which the renderer does not do.
DEFAULT_SUBMESHES = ("face", "head_neck", "mouth_socket", "gums_tongue", "teeth", "eyeball_left",
                     "eyeball_right")
#: Shorthand in ``Config.submeshes`` for every submesh (the full 26,719-vertex model).
ALL = "all"

NUM_VERTICES = 26719
NUM_POLYGONS = 26384
NOSE_TIP = 4841  # the largest z of the face in the ICT frame

ICT_TO_WORLD_ROTATION = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
CENTIMETRES_TO_METRES = 0.01


def ict_to_world(points_ict: np.ndarray) -> np.ndarray:
    """[..., 3] ICT frame (y-up, face +z, cm) -> [..., 3] world (z-up, face −y, metres)."""
    return CENTIMETRES_TO_METRES * (points_ict @ ICT_TO_WORLD_ROTATION.T)


def world_to_ict(points_world: np.ndarray) -> np.ndarray:
    """Inverse of :func:`ict_to_world`."""
    return (points_world @ ICT_TO_WORLD_ROTATION) / CENTIMETRES_TO_METRES


def resolve_submeshes(names) -> tuple[str, ...]:
    """Validate ``Config.submeshes`` and return the names in model order (``"all"`` expands).

    ``names``: a list of submesh names, or one name as a string.
    """
    if isinstance(names, str):
        names = [names]
    names = list(names)
    if not names:
        raise ConfigError("geometry.submeshes is empty; use e.g. [face, head_neck] or [all]")
    if ALL in names:
        return tuple(SUBMESHES)
    unknown = [name for name in names if name not in SUBMESHES]
    if unknown:
        raise ConfigError(f"unknown ICT submesh(es) {unknown} in geometry.submeshes; choose from "
                          f"{ALL!r} or {', '.join(SUBMESHES)}")
    return tuple(name for name in SUBMESHES if name in names)
