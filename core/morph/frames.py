"""Coordinate frames: morph's world frame and the y-up frame of glTF, OBJ and USD files.

* **morph world** (priors, the optimisation, the renderer, ``coefficients.json``): right-handed,
  z-up, metres, the object faces −y (its front is seen by a camera on the −y axis), +x is the
  object's left.
* **y-up** (glTF 2.0's convention, and what OBJ importers assume): right-handed, y-up, metres,
  the object faces +z. The GLB writer and reader (:mod:`morph.export.glb`,
  :mod:`morph.io.gltf`), the OBJ writer and reader (``up_axis="y"``, the default) and motion files read from glTF
  convert through :data:`MORPH_TO_Y_UP`.
* **USD** stages are written z-up (``upAxis = "Z"``) in morph's own frame, so USD needs no
  rotation (:mod:`morph.export.usd`).

:data:`MORPH_TO_Y_UP` is a proper rotation (determinant +1, −90° about x), so it also rotates the
vector part of a quaternion and keeps polygon winding.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .arrays import as_numpy

__all__ = ["MORPH_TO_Y_UP", "morph_to_gltf", "gltf_to_morph"]

#: rotation taking morph world (z-up, front −y) to a y-up frame whose front faces +z
#: (glTF's convention, and what OBJ importers assume): (x, y, z) -> (x, z, −y).
MORPH_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def morph_to_gltf(points: Any) -> np.ndarray:
    """[..., 3] morph world (z-up) -> y-up (glTF +y = morph +z, glTF +z = morph −y)."""
    return as_numpy(points, np.float64) @ MORPH_TO_Y_UP.T


def gltf_to_morph(points: Any) -> np.ndarray:
    """Inverse of :func:`morph_to_gltf`."""
    return as_numpy(points, np.float64) @ MORPH_TO_Y_UP
