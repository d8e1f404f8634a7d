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

A mesh made of parts (a dressed body) is shown part by part: every display of each part has its
own nodes (one GLB per part), so each part can be hidden (:meth:`MeshScene.set_part_visible`).

PNGs are encoded once per texture set and reused for every reshape; a new GLB is sent only
while the albedo display is on.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tempfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import UsageError
from ..export import encode_png, mesh_parts, part_topology, write_glb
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


@dataclasses.dataclass(eq=False)
class _Piece:
    """The scene nodes of one part of the mesh (or of the whole mesh, for a mesh of one part)."""

    name: str
    vertices: np.ndarray | None  # [n] indices into the full mesh; None: every vertex
    glb_topology: MeshTopology  # skin and morph targets dropped: the viewer sends posed vertices
    shaded: Any
    wire: Any
    path: str
    glb: Any = None
    glb_bytes: bytes | None = None
    shown: bool = True  # the part's "Show" toggle (always True for a mesh of one part)


def _node_name(name: str) -> str:
    """A scene-node path element for part ``name`` (viser paths are ``/``-separated)."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name) or "_"


class MeshScene:
    """The scene nodes of one asset under ``root``; ``update`` re-shapes them.

    A topology made of parts (``tile_names``: a dressed body, :mod:`morph.export.parts`) gets the
    nodes of every display per part, under ``root/parts/<part>``, so that :meth:`set_part_visible`
    hides one part (its GLB, its textureless and wireframe meshes) and keeps the others; every
    part is shown at first. A mesh of one part keeps its nodes directly under ``root``.
    """

    def __init__(self, server: Any, topology: MeshTopology, root: str = "/asset"):
        self.server, self.root = server, root
        self.topology = topology
        self._tmp = tempfile.TemporaryDirectory(prefix="morph-view-")
        self._pngs: dict[int, bytes] | None = None
        self._orm: dict[int, bytes] | None = None
        self._mode, self._skeleton_on, self._visible = "albedo", False, True
        self.verts_world: np.ndarray | None = None
        self.joints_world: np.ndarray | None = None
        parts = mesh_parts(topology)
        if parts:
            paths = [f"{root}/parts/{_node_name(part.name)}" for part in parts]
            paths = [path if paths.count(path) == 1 else f"{path}_{k}" for k, path in enumerate(paths)]
            pieces = [(part.name, part.vertices, part_topology(topology, part), path) for part, path in zip(parts, paths)]
        else:
            pieces = [("", None, topology, root)]
        self.pieces: list[_Piece] = []
        for name, vertices, piece_topology, path in pieces:
            faces = as_numpy(piece_topology.triangles, np.int64).astype(np.uint32)
            zeros = np.zeros((piece_topology.num_vertices, 3), np.float32)
            shaded = server.scene.add_mesh_simple(f"{path}/textureless", zeros, faces, color=_GREY,
                                                  side="double", visible=False)
            wire = server.scene.add_mesh_simple(f"{path}/wireframe", zeros, faces, color=(40, 40, 40),
                                                wireframe=True, visible=False)
            glb_topology = dataclasses.replace(piece_topology, expression_names=(), expression_deltas=None)
            self.pieces.append(_Piece(name, vertices, glb_topology, shaded, wire, path))
        self._bones = None

    # the nodes of a mesh of one part (or of its first part)
    @property
    def _shaded(self) -> Any:
        return self.pieces[0].shaded

    @property
    def _wire(self) -> Any:
        return self.pieces[0].wire

    @property
    def _glb(self) -> Any:
        return self.pieces[0].glb

    @property
    def glb_bytes(self) -> bytes | None:
        """The GLB the clients were last sent (the first part's, for a mesh made of parts: :meth:`part_glb`)."""
        return self.pieces[0].glb_bytes

    @property
    def mode(self) -> str:
        return self._mode

    @property
    def part_names(self) -> list[str]:
        """The parts' names, body first; empty for a mesh of one part."""
        return [piece.name for piece in self.pieces if piece.name]

    def _piece(self, name: str) -> _Piece:
        for piece in self.pieces:
            if piece.name and piece.name == name:
                return piece
        raise UsageError(f"no mesh part {name!r}; this mesh has {', '.join(self.part_names) or 'no parts'}")

    def part_glb(self, name: str) -> bytes | None:
        """The GLB of part ``name`` the clients were last sent."""
        return self._piece(name).glb_bytes

    def part_shown(self, name: str) -> bool:
        return self._piece(name).shown

    def set_part_visible(self, name: str, on: bool) -> None:
        """Show or hide part ``name`` in every display mode."""
        self._piece(name).shown = bool(on)
        self._show()

    @property
    def served_vertices(self) -> np.ndarray:
        """[N, 3] float32, world frame: the vertices the clients were last sent."""
        if self.pieces[0].vertices is None:
            return np.asarray(self._shaded.vertices)
        served = np.zeros((self.topology.num_vertices, 3), np.float32)
        for piece in self.pieces:
            served[piece.vertices] = np.asarray(piece.shaded.vertices)
        return served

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
        for piece in self.pieces:
            verts = self._piece_vertices(piece)
            piece.shaded.vertices = verts
            piece.wire.vertices = verts
        if self._mode == "albedo":
            self._send_glb()
        self._send_skeleton()

    def _piece_vertices(self, piece: _Piece) -> np.ndarray:
        return self.verts_world if piece.vertices is None else self.verts_world[piece.vertices]

    def set_mode(self, mode: str) -> None:
        if mode not in DISPLAY_MODES:
            raise ValueError(f"display mode {mode!r} is not one of {DISPLAY_MODES}")
        self._mode = mode
        if mode == "albedo" and self.verts_world is not None:
            self._send_glb()
        self._show()

    @property
    def visible(self) -> bool:
        """Whether the asset is shown at all (a viewer showing one of several: a run's level of detail)."""
        return self._visible

    def set_visible(self, on: bool) -> None:
        """Show or hide the whole asset (every part, every display, its skeleton); the part toggles are kept."""
        self._visible = bool(on)
        self._show()
        self._send_skeleton()

    def _show(self) -> None:
        for piece in self.pieces:
            shown = piece.shown and self._visible
            piece.shaded.visible = self._mode == "textureless" and shown
            piece.wire.visible = self._mode == "wireframe" and shown
            if piece.glb is not None:
                piece.glb.visible = self._mode == "albedo" and shown

    def show_skeleton(self, on: bool) -> None:
        self._skeleton_on = bool(on)
        self._send_skeleton()

    def _send_glb(self) -> None:
        orm = self._orm if self._pngs is not None else None  # an untextured grey display stays plain
        for index, piece in enumerate(self.pieces):
            path = write_glb(Path(self._tmp.name) / f"view{index}.glb", self._piece_vertices(piece), piece.glb_topology,
                             self._pngs, orm=orm, name=piece.name or "morph")
            piece.glb_bytes = path.read_bytes()
            piece.glb = self.server.scene.add_glb(f"{piece.path}/albedo", piece.glb_bytes, wxyz=_GLTF_TO_WORLD_WXYZ,
                                                  visible=self._mode == "albedo" and piece.shown and self._visible)

    def _send_skeleton(self) -> None:
        parents = np.asarray(self.topology.joint_parents, np.int64)
        if self.joints_world is None or not self._skeleton_on or not self._visible or not (parents >= 0).any():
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
