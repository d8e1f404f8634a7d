"""Frozen dataclasses passed between plugins and the core.

Frames and units used throughout morph:

* **world**: right-handed, z-up, metres; a prior's front faces −y.
* **camera**: OpenGL axes (x right, y up, looking down −z).
* **clip**: ``verts_clip = world_to_clip @ [x, y, z, 1]``; NDC = xyz / w in [−1, 1];
  NDC y points up, image row 0 is the *top* of the image (y_ndc = +1).
* **uv**: u right, v up, UDIM tiles: tile = 1001 + ⌊u⌋ + 10·⌊v⌋.

All tensors are CPU or CUDA ``torch.Tensor`` unless stated otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import torch

from .errors import InvalidMeshError

__all__ = ["MeshTopology", "MaterialRegions", "Cameras", "RasterOutput", "PromptEmbedding", "NoisePrediction",
           "DEFAULT_ROUGHNESS", "DEFAULT_METALNESS"]


@dataclass(frozen=True, eq=False)
class MeshTopology:
    """Connectivity and per-vertex attributes shared by every shape of a prior.

    Attributes:
        triangles: [F, 3] int64, vertex indices of the render triangles (polygons fan-split),
            counter-clockwise seen from outside.
        polygon_sizes: [P] int64, corners per source polygon (3 or 4; quads stay quads on export).
        polygon_vertices: [C] int64, vertex index of each polygon corner, C = polygon_sizes.sum().
        uvs: [T, 2] float32, UV coordinates with UDIM tile offsets (u in [0, 10), v >= 0).
        polygon_uvs: [C] int64, UV index of each polygon corner (per-corner UVs, seams allowed).
        triangle_uvs: [F, 3] int64, UV index of each render-triangle corner.
        triangle_polygon: [F] int64, source polygon of each render triangle.
        skin_joints: [N, I] int64 joint index per influence, or None when the prior is unrigged.
        skin_weights: [N, I] float32 weights, rows sum to 1 (zero-padded), or None.
        joint_names: J joint names (empty when unrigged).
        joint_parents: J parent indices, −1 for a root.
        expression_names: E names of expression targets (e.g. ARKit blend shapes), may be empty.
        expression_deltas: [E, N, 3] float32 vertex offsets in metres, or None.
        vertex_groups: name -> [n] int64 vertex indices (e.g. "face", "nose_tip").
        tile_names: UDIM tile -> name of the mesh part its polygons form, for meshes made of
            parts that exporters write as separate meshes (a dressed body: 1001 "body", 1002
            "male_casualsuit01", ...). Empty: the mesh is one part (a tile is only a texture).
        materials: per-polygon material names are not kept; UDIM tiles replace them.
    """

    triangles: torch.Tensor
    polygon_sizes: torch.Tensor
    polygon_vertices: torch.Tensor
    uvs: torch.Tensor
    polygon_uvs: torch.Tensor
    triangle_uvs: torch.Tensor
    triangle_polygon: torch.Tensor
    num_vertices: int
    skin_joints: torch.Tensor | None = None
    skin_weights: torch.Tensor | None = None
    joint_names: tuple[str, ...] = ()
    joint_parents: tuple[int, ...] = ()
    expression_names: tuple[str, ...] = ()
    expression_deltas: torch.Tensor | None = None
    vertex_groups: Mapping[str, torch.Tensor] = field(default_factory=dict)
    tile_names: Mapping[int, str] = field(default_factory=dict)

    @property
    def num_triangles(self) -> int:
        return int(self.triangles.shape[0])

    @property
    def num_quads(self) -> int:
        return int((self.polygon_sizes == 4).sum())

    @property
    def num_polygon_triangles(self) -> int:
        return int((self.polygon_sizes == 3).sum())

    @property
    def udim_tiles(self) -> list[int]:
        """Sorted UDIM tile numbers used by the UVs."""
        tiles = 1001 + torch.floor(self.uvs[:, 0]).long() + 10 * torch.floor(self.uvs[:, 1]).long()
        return sorted(int(t) for t in torch.unique(tiles[self.polygon_uvs]))

    @property
    def is_rigged(self) -> bool:
        return self.skin_weights is not None and len(self.joint_names) > 0


#: roughness of a prior without region data: MPFB2's skin ("body" of anny's
#: ``data/mpfb2/settings/enhanced_settings.default.json``, 0.45)
DEFAULT_ROUGHNESS = 0.45
#: metalness of a prior without region data: skin is a dielectric (MPFB2's Principled BSDF has Metallic 0)
DEFAULT_METALNESS = 0.0


@dataclass(frozen=True, eq=False)
class MaterialRegions:
    """Surface constants per region of a prior's source polygons: the roughness and metalness
    channels of the ORM texture (``morph.render.orm``) are these values, constant per region.

    Attributes:
        names: R region names (e.g. ``"skin"``, ``"lips"``, ``"fingernails"``).
        roughness: R values in [0, 1], glTF's perceptual roughness (Blender's Principled "Roughness").
        metalness: R values in [0, 1].
        polygon_region: [P] int64, the region of each source polygon (index into ``names``).
        source: where the values come from, in words (shown in docs and messages).
    """

    names: tuple[str, ...]
    roughness: tuple[float, ...]
    metalness: tuple[float, ...]
    polygon_region: torch.Tensor
    source: str = ""

    def __post_init__(self) -> None:
        count = len(self.names)
        if count == 0 or len(self.roughness) != count or len(self.metalness) != count:
            raise InvalidMeshError(f"material regions need one roughness and one metalness per region name; got "
                                   f"{count} names, {len(self.roughness)} roughness, {len(self.metalness)} metalness")
        for what, values in (("roughness", self.roughness), ("metalness", self.metalness)):
            bad = [(n, v) for n, v in zip(self.names, values) if not 0.0 <= float(v) <= 1.0]
            if bad:
                raise InvalidMeshError(f"material region {what} must lie in [0, 1]; got {bad[:3]}")
        region = self.polygon_region
        if region.dim() != 1 or (region.numel() and (int(region.min()) < 0 or int(region.max()) >= count)):
            raise InvalidMeshError(f"polygon_region must be [P] indices into the {count} region names")

    @classmethod
    def uniform(cls, num_polygons: int, name: str = "skin", roughness: float = DEFAULT_ROUGHNESS,
                metalness: float = DEFAULT_METALNESS, source: str = "") -> "MaterialRegions":
        """One region over all ``num_polygons`` polygons (default: MPFB2's skin, dielectric)."""
        return cls((name,), (float(roughness),), (float(metalness),),
                   torch.zeros(int(num_polygons), dtype=torch.int64),
                   source or "morph's default: MPFB2's skin roughness 0.45, metalness 0")

    def per_polygon(self) -> tuple[torch.Tensor, torch.Tensor]:
        """([P] roughness, [P] metalness) float32 of every polygon."""
        roughness = torch.tensor(self.roughness, dtype=torch.float32)
        metalness = torch.tensor(self.metalness, dtype=torch.float32)
        region = self.polygon_region.long().cpu()
        return roughness[region], metalness[region]


@dataclass(frozen=True, eq=False)
class Cameras:
    """V cameras looking at the origin of a normalised object: pinhole, or orthographic.

    Attributes:
        world_to_clip: [V, 4, 4] float32, projection @ view (OpenGL convention); clip w = 1
            for orthographic cameras (an affine projection).
        camera_to_world: [V, 4, 4] float32, camera pose with OpenGL axes (right, up, back).
        fov_y_deg: [V] float32, vertical field of view in degrees (0 for orthographic cameras).
        azimuth_deg: [V] float32, morph azimuth: 0 = in front of the object (on −y), 90 = on +x.
        elevation_deg: [V] float32, above the xy plane.
        distance: [V] float32, camera distance from the origin in normalised object units.
        ortho_half_height: [V] float32, half the image height in normalised object units for
            orthographic (parallel-projection) cameras; None for pinhole cameras.
    """

    world_to_clip: torch.Tensor
    camera_to_world: torch.Tensor
    fov_y_deg: torch.Tensor
    azimuth_deg: torch.Tensor
    elevation_deg: torch.Tensor
    distance: torch.Tensor
    ortho_half_height: torch.Tensor | None = None

    @property
    def is_orthographic(self) -> bool:
        """Whether these are parallel-projection cameras (``morph.render.cameras.orthographic_cameras``)."""
        return self.ortho_half_height is not None

    @property
    def num_views(self) -> int:
        return int(self.world_to_clip.shape[0])

    @property
    def eye_world(self) -> torch.Tensor:
        """[V, 3] camera centres in the frame of ``world_to_clip``."""
        return self.camera_to_world[:, :3, 3]

    def to(self, device: torch.device | str) -> "Cameras":
        half_height = None if self.ortho_half_height is None else self.ortho_half_height.to(device)
        return Cameras(*(getattr(self, f).to(device) for f in
                         ("world_to_clip", "camera_to_world", "fov_y_deg", "azimuth_deg",
                          "elevation_deg", "distance")), ortho_half_height=half_height)


@dataclass(frozen=True, eq=False)
class RasterOutput:
    """What a rasterizer returns; not differentiable (barycentrics are recomputed by the core).

    Attributes:
        triangle_id: [V, H, W] int64, visible triangle per pixel centre, −1 for background.
            Row 0 is the top of the image.
        depth: [V, H, W] float32, clip-space w (view depth) of the visible surface, +inf background.
    """

    triangle_id: torch.Tensor
    depth: torch.Tensor

    @property
    def mask(self) -> torch.Tensor:
        """[V, H, W] bool, covered pixels."""
        return self.triangle_id >= 0


@dataclass(frozen=True, eq=False)
class PromptEmbedding:
    """Text conditioning of a diffusion prior.

    Attributes:
        cond: [1, L, D] embedding of the (templated) prompt, or [B, L, D] with one row per view
            of the batch (view-dependent prompts: a prior expands either to its batch).
        uncond: [1, L, D] embedding of the negative prompt (the unconditional slot of CFG).
        prompt: the text actually encoded; negative_prompt likewise.
        token_counts: (tokens ``prompt`` became, tokens ``negative_prompt`` became), start and end
            tokens included, counted by the one tokenisation that made the embedding, before the
            text encoder's cut; None from a prior whose encoder reads texts of any length.
        token_limit: how many tokens the text encoder reads (77 for CLIP); None likewise.
    """

    cond: torch.Tensor
    uncond: torch.Tensor
    prompt: str = ""
    negative_prompt: str = ""
    token_counts: tuple[int, int] | None = None
    token_limit: int | None = None


@dataclass(frozen=True, eq=False)
class NoisePrediction:
    """Raw model outputs for the unconditional and conditional branches of CFG.

    Attributes:
        uncond, cond: [B, C, h, w] in the model's own parameterisation
            (``DiffusionPrior.prediction_type``: "epsilon" or "v_prediction").
    """

    uncond: torch.Tensor
    cond: torch.Tensor
