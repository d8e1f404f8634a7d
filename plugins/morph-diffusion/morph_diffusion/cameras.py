"""MVDream's camera conditioning from morph's cameras (see ``morph.render.cameras`` for morph's convention).

The MVDream camera input is MVDream's own camera-to-world matrix (z-up world, OpenGL camera
axes, eye at unit distance) for MVDream azimuth α + 90, flattened row-major; pinned against
MVDream's ``camera_utils`` by ``plugins/morph-diffusion/tests/test_cameras.py``.
"""

from __future__ import annotations

import torch

from morph.types import Cameras

__all__ = ["mvdream_camera_input"]


def mvdream_camera_input(cameras: Cameras) -> torch.Tensor:
    """[V, 16] MVDream camera conditioning: c2w in MVDream's frame, unit distance, row-major.

    MVDream's ``get_camera`` puts its azimuth 0 on −y and 90 on +x (z-up after its Blender
    conversion); threestudio, whose cameras MVDream's SDS code was run with, puts the object's
    front (its azimuth 0) on +x, i.e. MVDream azimuth 90. morph's front is on −y, so a morph
    azimuth α is MVDream azimuth α + 90: the morph pose rotated by +90° about z (x ← −y, y ← x).
    """
    pose = cameras.camera_to_world.clone()
    pose[:, :3, 3] = pose[:, :3, 3] / pose[:, :3, 3].norm(dim=-1, keepdim=True)
    rotate = torch.tensor([[0.0, -1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0],
                           [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]],
                          dtype=pose.dtype, device=pose.device)
    return (rotate @ pose).reshape(pose.shape[0], 16)

