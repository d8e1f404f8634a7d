"""``render_views``: the one differentiable frame the engine, previews, turntables and scoring call.

world vertices ─normalise (differentiable)─► clip ─renderer.rasterize─► triangle ids
    ─barycentrics─► positions, normals, uvs ─► albedo · Lambertian shading ─► composite over
    the background ─silhouette antialias─► rgb, alpha

Differentiable w.r.t. the vertices (barycentrics, normals and silhouette edges) and w.r.t. the
parameters of an albedo or background field. Albedo callables (such as
:class:`~morph.render.field.AlbedoField`) receive **normalised object coordinates**: world
positions mapped into the unit cube by :func:`~morph.render.cameras.normalization` of the
vertices being rendered (per view when the vertices are given per view).

The normalisation passes its gradient, so a render (and its gradient) is exactly invariant to a
uniform scale and a translation of the shape: an image loss in the normalised frame cannot move
the coefficients that only size or place the object. A loss whose cameras are fixed in some
*world-anchored* frame (the reconstruction objective) passes ``frame=(center, scale)``: then
projection and shading happen in that fixed frame and the object's size and position count.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import Callable, Union

import torch

from ..errors import InvalidMeshError, TopologyMismatchError
from ..protocols import Renderer
from ..types import Cameras, MeshTopology, RasterOutput
from .antialias import HalfEdges, SilhouettePairs, half_edges, silhouette_pairs
from .barycentrics import Fragments, barycentrics
from .cameras import (ndc_focal, normalization, normalize_vertices, project_to_clip, raster_clip,
                      view_depth_from_raster)
from .interpolate import interpolate, interpolate_corners
from .shading import PointLights, camera_lights, lambertian, vertex_normals
from .. import kernels
from ..kernels import composite, upsample_background
from .part_field import PartAlbedoField
from .texture import TextureAlbedo

__all__ = ["render_views", "RenderedViews", "TextureAlbedo"]


Albedo = Union[None, Callable[[torch.Tensor], torch.Tensor], torch.Tensor, TextureAlbedo]
Background = Union[None, float, torch.Tensor, Callable[[torch.Tensor], torch.Tensor]]


@dataclass(frozen=True, eq=False)
class RenderedViews:
    """One rendered frame of V views.

    Attributes:
        rgb: [V, 3, H, W] in [0, 1], composited over the background and antialiased.
        alpha: [V, 1, H, W] antialiased coverage (1 inside, fractional on silhouettes).
        mask: [V, 1, H, W] bool, pixel centres covered by the mesh.
        depth: [V, 1, H, W] view depth in normalised object units (+inf on background).
        raster: the renderer's output; fragments: the covered pixels with their barycentrics.
        textureless: whether shading alone was rendered (no albedo).
        object_center: [3] or [V, 3] and object_scale: [] or [V] — normalised = (world − center) / scale
            (the shape's own normalisation, detached).
    """

    rgb: torch.Tensor
    alpha: torch.Tensor
    mask: torch.Tensor
    depth: torch.Tensor
    raster: RasterOutput
    fragments: Fragments
    textureless: bool
    object_center: torch.Tensor
    object_scale: torch.Tensor


_edge_cache: "weakref.WeakKeyDictionary[MeshTopology, HalfEdges]" = weakref.WeakKeyDictionary()


def _half_edges(topology: MeshTopology, device: torch.device) -> HalfEdges:
    edges = _edge_cache.get(topology)
    if edges is None or edges.twin_face.device != device:
        edges = half_edges(topology.triangles.to(device), topology.num_vertices)
        _edge_cache[topology] = edges
    return edges


def _check_inputs(verts_world: torch.Tensor, topology: MeshTopology, cameras: Cameras) -> torch.Tensor:
    if verts_world.dim() == 2:
        verts_world = verts_world[None]
    if verts_world.dim() != 3 or verts_world.shape[-1] != 3:
        raise InvalidMeshError(f"vertices must be [N, 3] or [V, N, 3]; got {tuple(verts_world.shape)}")
    if verts_world.shape[1] != topology.num_vertices:
        raise TopologyMismatchError(f"{verts_world.shape[1]} vertices given for a topology of "
                                    f"{topology.num_vertices}; render the prior's own vertices")
    if verts_world.shape[0] not in (1, cameras.num_views):
        raise InvalidMeshError(f"{verts_world.shape[0]} vertex sets for {cameras.num_views} cameras; "
                               "give one shared [N, 3] set or one per view")
    return verts_world


def _grid_directions(cameras: Cameras, height: int, width: int, dtype: torch.dtype) -> torch.Tensor:
    """[V, H, W, 3] unit world directions of the camera rays through every pixel centre (row 0 = top)."""
    device = cameras.world_to_clip.device
    if cameras.is_orthographic:  # parallel rays: every pixel looks along the camera's −z axis
        forward = -cameras.camera_to_world[:, :3, 2].to(dtype)
        return forward[:, None, None, :].expand(forward.shape[0], height, width, 3)
    x_ndc = (2 * torch.arange(width, device=device) + 1).to(dtype) / width - 1
    y_ndc = 1 - (2 * torch.arange(height, device=device) + 1).to(dtype) / height
    focal = ndc_focal(cameras.fov_y_deg.to(device=device, dtype=dtype))[:, None, None]  # [V, 1, 1]
    views = focal.shape[0]
    shape = (views, height, width)
    rays = torch.stack([((x_ndc * (width / height))[None, None, :] / focal).expand(shape),
                        (y_ndc[None, :, None] / focal).expand(shape),
                        -torch.ones(shape, dtype=dtype, device=device)], dim=-1).reshape(views, -1, 3)
    rotation = cameras.camera_to_world[:, :3, :3].to(dtype)
    return torch.nn.functional.normalize(torch.bmm(rays, rotation.transpose(1, 2)), dim=-1).reshape(
        views, height, width, 3)


#: side of the grid on which a background callable is evaluated before bilinear upsampling
BACKGROUND_GRID = 64


def _background_image(background: Callable[[torch.Tensor], torch.Tensor], cameras: Cameras, height: int,
                      width: int, dtype: torch.dtype) -> torch.Tensor:
    """[V·H·W, 3] background colours of every pixel from a callable on view directions.

    A background field is a smooth function of the direction (a low-degree spherical-harmonics
    encoding), so above ``BACKGROUND_GRID`` pixels it is evaluated on a grid an integer stride
    coarser, with the same cameras, and upsampled bilinearly (pixel centres aligned): at 256² that is 1/16 of the
    MLP work for a difference far below one 8-bit level (``tests/render/test_pipeline.py``).
    On the CPU the upsampling runs as compiled loops on the channels-last grid
    (:mod:`morph.kernels.upsample_background`).
    """
    views = cameras.num_views
    stride = max(1, min(height, width) // BACKGROUND_GRID)
    if height % stride or width % stride:
        stride = 1  # keep the exact aspect ratio: only whole strides are coarsened
    coarse_h, coarse_w = height // stride, width // stride
    directions = _grid_directions(cameras, coarse_h, coarse_w, dtype)
    colors = background(directions.reshape(-1, 3)).to(dtype)
    if (coarse_h, coarse_w) != (height, width):
        grid = colors.reshape(views, coarse_h, coarse_w, 3)
        return kernels.dispatch("upsample_background", grid, height, width)
    return colors


def _upsample_reference(grid: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """[V, h, w, C] channels-last grid -> [V·H·W, C], bilinear with pixel centres aligned."""
    grid = torch.nn.functional.interpolate(grid.permute(0, 3, 1, 2), size=(height, width), mode="bilinear",
                                           align_corners=False)
    return grid.permute(0, 2, 3, 1).reshape(-1, grid.shape[1])


def _upsample_cpu(grid: torch.Tensor, height: int, width: int) -> torch.Tensor:
    return upsample_background.upsample_bilinear(grid, height, width, torch.get_num_threads()).reshape(-1, grid.shape[-1])


def _upsample_background_case() -> kernels.KernelCase:
    """A 6 × 5 background grid of two views upsampled to 24 × 20."""
    from .probe_scene import seeded

    grid = torch.rand(2, 6, 5, 3, generator=seeded(7)).requires_grad_(True)
    return kernels.KernelCase(args=(grid, 24, 20), grad=(0,), rtol=1e-5, atol=1e-6, thread_identical=True)


kernels.register(kernels.Kernel(
    "upsample_background", reference=_upsample_reference, cpu=_upsample_cpu, dtypes=(torch.float32,),
    case=_upsample_background_case, modules=("morph.kernels.upsample_background",)))


def _albedo_at(albedo: Albedo, fragments: Fragments, points: torch.Tensor, topology: MeshTopology) -> torch.Tensor:
    if isinstance(albedo, PartAlbedoField):  # each pixel reads its triangle's part's field
        parts = albedo.triangle_parts(topology, points.device).index_select(0, fragments.triangle)
        return albedo(points, parts).to(points.dtype)
    if isinstance(albedo, TextureAlbedo):
        uvs = albedo.uvs.to(device=points.device, dtype=points.dtype).index_select(0, fragments.triangle)
        return albedo.sample(interpolate_corners(uvs, fragments.bary))
    if isinstance(albedo, torch.Tensor):
        return interpolate(albedo.to(device=points.device, dtype=points.dtype), fragments)
    return albedo(points).to(points.dtype)


def _compose(color: torch.Tensor, background: Background, fragments: Fragments, cameras: Cameras,
             pairs: SilhouettePairs | None) -> torch.Tensor:
    """[V·H·W, 4] rgb + coverage: foreground over the background, blended across silhouettes.

    Works on compact per-pixel lists and writes the dense image once: the colours a silhouette
    pair blends come from the fragment colours and the background directly.
    """
    dtype, device, size = color.dtype, color.device, fragments.num_pixels
    foreground = torch.cat([color, torch.ones_like(color[:, :1])], dim=1)
    if background is None or isinstance(background, (float, int, torch.Tensor)):
        fill = torch.as_tensor(1.0 if background is None else background, dtype=dtype, device=device)
        flat_background = torch.cat([fill.expand(3), torch.zeros(1, dtype=dtype, device=device)])
        image = flat_background.expand(size, 4).clone()
        background_at = lambda pixel: flat_background.expand(pixel.shape[0], 4)  # noqa: E731
    else:
        image = torch.cat([_background_image(background, cameras, fragments.height, fragments.width, dtype),
                           torch.zeros(size, 1, dtype=dtype, device=device)], dim=1)
        background_at = lambda pixel, read=image: read.index_select(0, pixel)  # noqa: E731
    delta = None
    if pairs is not None and pairs.inside.numel():
        lookup = torch.full((size,), -1, dtype=torch.int64, device=device)
        lookup[fragments.pixel] = torch.arange(fragments.pixel.numel(), device=device)
        inside_color = foreground.index_select(0, lookup.index_select(0, pairs.inside))
        outside_fragment = lookup.index_select(0, pairs.outside)
        outside_color = torch.where((outside_fragment >= 0)[:, None],
                                    foreground.index_select(0, outside_fragment.clamp(min=0)),
                                    background_at(pairs.outside))
        delta = pairs.amount[:, None].to(dtype) * (inside_color - outside_color)
    # in place: ``image`` is this function's own fresh tensor and no backward saves it, so the
    # two 4-channel full-frame clones of the out-of-place forms are not needed
    image.index_put_((fragments.pixel,), foreground)
    if delta is not None:
        image.index_add_(0, pairs.target, delta)
    return image


def _composite(color: torch.Tensor, background: Background, fragments: Fragments, cameras: Cameras,
               pairs: SilhouettePairs | None) -> tuple[torch.Tensor, torch.Tensor]:
    """(rgb [V, 3, H, W], alpha [V, 1, H, W]): :func:`_compose`, or its compiled loops on the CPU."""
    return kernels.dispatch("composite", color, background, fragments, cameras, pairs)


def _composite_cpu(color: torch.Tensor, background: Background, fragments: Fragments, cameras: Cameras,
                   pairs: SilhouettePairs | None) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`_composite` as compiled loops (:mod:`morph.kernels.composite`)."""
    views, height, width = fragments.num_views, fragments.height, fragments.width
    if callable(background) and not isinstance(background, torch.Tensor):
        backdrop = _background_image(background, cameras, height, width, color.dtype)
    else:
        backdrop = torch.as_tensor(1.0 if background is None else background, dtype=color.dtype).expand(3)
    if pairs is None:
        empty = torch.zeros(0, dtype=torch.int64)
        inside = outside = target = empty
        amount = torch.zeros(0, dtype=color.dtype)
    else:
        inside, outside, target, amount = pairs.inside, pairs.outside, pairs.target, pairs.amount.to(color.dtype)
    return composite.compose(color, backdrop.to(color.dtype), fragments.pixel, inside, outside, target, amount,
                             views, height, width)


def _composite_reference(color: torch.Tensor, background: Background, fragments: Fragments, cameras: Cameras,
                         pairs: SilhouettePairs | None) -> tuple[torch.Tensor, torch.Tensor]:
    height, width = fragments.height, fragments.width
    image = _compose(color, background, fragments, cameras, pairs).reshape(-1, height, width, 4)
    return image[..., :3].permute(0, 3, 1, 2).contiguous(), image[..., 3:].permute(0, 3, 1, 2).contiguous()


def render_views(verts_world: torch.Tensor, topology: MeshTopology, cameras: Cameras, renderer: Renderer,
                 resolution: tuple[int, int], albedo: Albedo = None, background: Background = None,
                 light: PointLights | None = None, textureless: bool | None = None, *,
                 cull_backfaces: bool = False, antialias: bool = True,
                 frame: tuple[torch.Tensor, torch.Tensor] | None = None) -> RenderedViews:
    """Render V views of a mesh, differentiably.

    Args:
        verts_world: [N, 3] (one shape for all views) or [V, N, 3], world frame (z-up, metres).
        topology: the mesh's topology (``triangles``; ``uvs`` for texture albedo).
        cameras: V cameras in normalised object coordinates (``sample_cameras``, ``orbit_cameras``,
            ``orthographic_cameras``).
        renderer: any ``Renderer`` plugin (rasterizes only).
        resolution: (H, W) in pixels; H != W widens the view horizontally (fov is vertical).
        albedo: None (white: shading only), a callable on [P, 3] normalised object coordinates
            returning [P, 3] rgb (an ``AlbedoField``), a ``PartAlbedoField`` (each pixel reads the
            field of its triangle's part, by ``topology.tile_names``), per-vertex colours [N, 3] /
            [V, N, 3], or a ``TextureAlbedo``.
        background: None (white), a grey level, an rgb [3] colour, or a callable on [Q, 3] unit
            world view directions returning [Q, 3] rgb (a ``BackgroundField``).
        light: point lights in normalised object coordinates; None puts one at each camera.
        textureless: render the shading alone (the albedo is not evaluated); None = False.
        cull_backfaces: skip clockwise triangles (valid for closed meshes; faster).
        antialias: silhouette-edge antialiasing (gives coverage its gradient).
        frame: None (cameras and lights live in the shape's own normalised frame: renders are
            invariant to its scale and position), or a fixed (center [3], scale []) in which
            they live (world-anchored cameras; the albedo is still queried in the shape's own
            normalised coordinates).
    """
    height, width = (int(r) for r in resolution)
    verts_world = _check_inputs(verts_world, topology, cameras)
    device, dtype = verts_world.device, verts_world.dtype
    cameras = cameras.to(device)
    shared = verts_world.shape[0] == 1
    verts = verts_world[0] if shared else verts_world
    center, scale = normalization(verts)
    verts_norm = normalize_vertices(verts, center, scale)
    verts_frame = verts_norm if frame is None else \
        normalize_vertices(verts, *(torch.as_tensor(v, device=device, dtype=dtype) for v in frame))
    verts_clip = project_to_clip(verts_frame, cameras.world_to_clip)
    if height != width:  # the cameras' projection is square; widen x so that pixels stay square
        verts_clip = verts_clip * torch.tensor([height / width, 1.0, 1.0, 1.0], dtype=dtype, device=device)
    verts_clip = verts_clip.contiguous()  # once here: the rasterizer and the screen-space passes read it flat
    # the same points with w carrying depth for orthographic cameras (w = 1 there; see cameras.py)
    depth_clip = raster_clip(verts_clip, cameras).contiguous() if cameras.is_orthographic else verts_clip
    triangles = topology.triangles.to(device)
    raster = renderer.rasterize(depth_clip.detach(), triangles, (height, width), cull_backfaces=cull_backfaces)
    raster = RasterOutput(triangle_id=raster.triangle_id.to(device), depth=raster.depth.to(device))
    fragments = barycentrics(verts_clip, triangles, raster)

    normals = vertex_normals(verts_frame, triangles)
    attributes = [verts_frame, normals] if frame is None else [verts_frame, normals, verts_norm]
    points, frag_normals, *own = interpolate(torch.cat(attributes, dim=-1), fragments).split(3, dim=-1)
    albedo_points = own[0] if own else points
    light = light if light is not None else camera_lights(cameras)
    shading = lambertian(frag_normals, points, light.position.to(device, dtype), cameras.eye_world.to(dtype),
                         light.ambient, light.diffuse, view=fragments.view)
    textureless = bool(textureless)
    color = shading.expand(-1, 3) if textureless or albedo is None else \
        shading * _albedo_at(albedo, fragments, albedo_points, topology)

    pairs = None
    if antialias:
        pairs = silhouette_pairs(depth_clip, triangles, _half_edges(topology, device), raster,
                                 cull_backfaces=cull_backfaces)
    rgb, alpha = _composite(color, background, fragments, cameras, pairs)
    return RenderedViews(rgb=rgb, alpha=alpha, mask=raster.mask[:, None],
                         depth=view_depth_from_raster(raster.depth, cameras)[:, None], raster=raster,
                         fragments=fragments,
                         textureless=textureless, object_center=center.detach(),
                         object_scale=scale.detach())


def _composite_case() -> kernels.KernelCase:
    """Fragment colours over a solid colour, blended across the probe scene's silhouette pairs."""
    from .antialias import _silhouette_pairs_reference
    from .barycentrics import _barycentrics_reference
    from .probe_scene import probe_scene, seeded

    clip, triangles, raster, cameras = probe_scene()
    fragments = _barycentrics_reference(clip.detach(), triangles, raster)
    pairs = _silhouette_pairs_reference(clip.detach(), triangles, half_edges(triangles, clip.shape[1]), raster,
                                        True, 0.06)
    color = torch.rand(fragments.pixel.shape[0], 3, generator=seeded(8)).requires_grad_(True)
    backdrop = torch.tensor([0.2, 0.5, 0.9], requires_grad=True)
    return kernels.KernelCase(args=(color, backdrop, fragments, cameras, pairs), grad=(0, 1), rtol=1e-4,
                              atol=1e-5)


kernels.register(kernels.Kernel(
    "composite", reference=_composite_reference, cpu=_composite_cpu, case=_composite_case,
    modules=("morph.kernels.composite",)))
