"""One shape of a prior in a viser scene: textured as exported, textureless, wireframe, skeleton.

* **albedo**: the GLB that :func:`morph.export.write_glb` writes for a run (one primitive per
  UDIM tile with that tile's texture and, where the run has it, its ORM texture — occlusion,
  roughness, metalness — which three.js shows as the material's aoMap, roughnessMap and
  metalnessMap; normals computed before seams are split), without skin and
  morph targets — the viewer poses the vertices itself. glTF is y-up, so the node is turned by
  +90° about x back into morph's world (z-up, front −y), the scene's frame.
* **textureless** / **wireframe**: plain meshes whose vertices are updated in place (cheap).
* **skeleton**: one line segment per joint with a parent, from ``joints_world`` and
  ``topology.joint_parents``.

PNGs are encoded once per texture set and reused for every reshape; a new GLB is sent only
while the albedo display is on.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..export import encode_png, write_glb
from ..arrays import as_numpy
from ..types import MeshTopology

__all__ = ["MeshScene", "DISPLAY_MODES", "frame_camera"]

DISPLAY_MODES = ("albedo", "textureless", "wireframe")
_GLTF_TO_WORLD_WXYZ = (math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0)  # +90° about x
_GREY = (190, 190, 190)
_SKELETON_COLOUR = (230, 60, 40)


def frame_camera(server: Any, verts_world: np.ndarray) -> None:
    """Point new (and connected) clients' cameras at the mesh from the front-left, mesh filling the view."""
    lower, upper = verts_world.min(axis=0), verts_world.max(axis=0)
    center = (lower + upper) / 2
    radius = max(float(np.linalg.norm(upper - lower)) / 2, 1e-3)
    position = center + radius * np.array([1.3, -3.0, 1.0])
    server.initial_camera.position = tuple(position)
    server.initial_camera.look_at = tuple(center)
    server.initial_camera.up = (0.0, 0.0, 1.0)
    for client in server.get_clients().values():
        client.camera.position, client.camera.look_at = tuple(position), tuple(center)


class MeshScene:
    """The scene nodes of one asset under ``root``; ``update`` re-shapes them."""

    def __init__(self, server: Any, topology: MeshTopology, root: str = "/asset"):
        self.server, self.root = server, root
        # skin and morph targets would be dead weight: the viewer sends posed vertices
        self.topology = topology
        self._glb_topology = dataclasses.replace(topology, expression_names=(), expression_deltas=None)
        self._tmp = tempfile.TemporaryDirectory(prefix="morph-view-")
        self._pngs: dict[int, bytes] | None = None
        self._orm: dict[int, bytes] | None = None
        self._mode, self._skeleton_on = "albedo", False
        self.verts_world: np.ndarray | None = None
        self.joints_world: np.ndarray | None = None
        self.glb_bytes: bytes | None = None
        faces = as_numpy(topology.triangles, np.int64).astype(np.uint32)
        zeros = np.zeros((topology.num_vertices, 3), np.float32)
        self._shaded = server.scene.add_mesh_simple(f"{root}/textureless", zeros, faces, color=_GREY,
                                                    side="double", visible=False)
        self._wire = server.scene.add_mesh_simple(f"{root}/wireframe", zeros, faces, color=(40, 40, 40),
                                                  wireframe=True, visible=False)
        self._glb = None
        self._bones = None

    @property
    def mode(self) -> str:
        return self._mode

    @property
    def served_vertices(self) -> np.ndarray:
        """[N, 3] float32, world frame: the vertices the clients were last sent."""
        return np.asarray(self._shaded.vertices)

    def set_textures(self, textures: Mapping[int, Any] | None) -> None:
        """tile -> uint8 [H, W, 3] (row 0 = top) or PNG bytes; None shows the albedo display grey."""
        self._pngs = None if textures is None else {
            int(tile): image if isinstance(image, bytes) else encode_png(image) for tile, image in textures.items()}
        if self.verts_world is not None:
            self._send_glb()

    def set_orm(self, orm: Mapping[int, Any] | None) -> None:
        """tile -> uint8 [H, W, 3] ORM texture (or PNG bytes) of the run; three.js's GLTFLoader turns it into the
        MeshStandardMaterial's aoMap, roughnessMap and metalnessMap. None: constant roughness, no occlusion."""
        self._orm = None if not orm else {
            int(tile): image if isinstance(image, bytes) else encode_png(image) for tile, image in orm.items()}
        if self.verts_world is not None:
            self._send_glb()

    def update(self, verts_world: Any, joints_world: Any | None = None) -> None:
        """verts_world: [N, 3] world frame; joints_world: [J, 3] or None (no skeleton)."""
        self.verts_world = as_numpy(verts_world, np.float32).reshape(-1, 3)
        self.joints_world = None if joints_world is None else as_numpy(joints_world, np.float32).reshape(-1, 3)
        self._shaded.vertices = self.verts_world
        self._wire.vertices = self.verts_world
        if self._mode == "albedo":
            self._send_glb()
        self._send_skeleton()

    def set_mode(self, mode: str) -> None:
        if mode not in DISPLAY_MODES:
            raise ValueError(f"display mode {mode!r} is not one of {DISPLAY_MODES}")
        self._mode = mode
        if mode == "albedo" and self.verts_world is not None:
            self._send_glb()
        self._shaded.visible = mode == "textureless"
        self._wire.visible = mode == "wireframe"
        if self._glb is not None:
            self._glb.visible = mode == "albedo"

    def show_skeleton(self, on: bool) -> None:
        self._skeleton_on = bool(on)
        self._send_skeleton()

    def _send_glb(self) -> None:
        orm = self._orm if self._pngs is not None else None  # an untextured grey display stays plain
        path = write_glb(Path(self._tmp.name) / "view.glb", self.verts_world, self._glb_topology, self._pngs, orm=orm)
        self.glb_bytes = path.read_bytes()
        self._glb = self.server.scene.add_glb(f"{self.root}/albedo", self.glb_bytes, wxyz=_GLTF_TO_WORLD_WXYZ,
                                              visible=self._mode == "albedo")

    def _send_skeleton(self) -> None:
        parents = np.asarray(self.topology.joint_parents, np.int64)
        if self.joints_world is None or not self._skeleton_on or not (parents >= 0).any():
            if self._bones is not None:
                self._bones.visible = False
            return
        children = np.nonzero(parents >= 0)[0]
        segments = np.stack([self.joints_world[parents[children]], self.joints_world[children]], axis=1)
        self._bones = self.server.scene.add_line_segments(f"{self.root}/skeleton", segments, _SKELETON_COLOUR,
                                                          thickness=3.0, thickness_units="screen")

    def remove(self) -> None:
        self.server.scene.remove_by_name(self.root)
        self._tmp.cleanup()
