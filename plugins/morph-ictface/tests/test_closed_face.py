"""The default ictface render is closed: no background inside the face at the eyes and mouth."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from morph.render.turntable import turntable_cameras
from morph.render.pipeline import render_views
from morph_renderers.torch_raster import TorchRenderer

pytestmark = pytest.mark.slow  # the session's first prior converts 153 OBJ files (~6 s)


def _holes(mask: np.ndarray) -> np.ndarray:
    """Background pixels of a [H, W] silhouette that the outside cannot reach (4-connected)."""
    outside = np.zeros_like(mask)
    outside[0, :], outside[-1, :], outside[:, 0], outside[:, -1] = (~mask[0, :], ~mask[-1, :],
                                                                    ~mask[:, 0], ~mask[:, -1])
    while True:
        grown = outside.copy()
        grown[1:] |= outside[:-1]
        grown[:-1] |= outside[1:]
        grown[:, 1:] |= outside[:, :-1]
        grown[:, :-1] |= outside[:, 1:]
        grown &= ~mask
        if np.array_equal(grown, outside):
            return ~mask & ~outside
        outside = grown


def _front_holes(prior, expression: str | None = None) -> int:
    topology = prior.topology
    verts = prior.vertices(torch.zeros(1, prior.num_coefficients))[0]
    if expression is not None:
        verts = verts + topology.expression_deltas[list(topology.expression_names).index(expression)]
    cameras = turntable_cameras()
    front = type(cameras)(**{key: getattr(cameras, key)[:1] for key in
                             ("world_to_clip", "camera_to_world", "fov_y_deg", "azimuth_deg",
                              "elevation_deg", "distance")})
    rendered = render_views(verts, topology, front, TorchRenderer(), (256, 256), cull_backfaces=True)
    return int(_holes(rendered.mask[0, 0].numpy()).sum())


def test_the_open_face_shows_the_background_through_eyes_and_mouth(face_prior):
    # the test can fail: without eyeballs and mouth interior the holes are there to count
    assert _front_holes(face_prior) > 20
    assert _front_holes(face_prior, "jawOpen") > _front_holes(face_prior) + 100


def test_the_default_face_is_closed_at_the_eyes_and_the_open_mouth(default_prior):
    assert _front_holes(default_prior) == 0
    assert _front_holes(default_prior, "jawOpen") == 0
