"""Cameras around a normalised object: the thesis' random views and fixed orbits.

Conventions (pinned by ``tests/render/test_cameras.py``):

* The object is rendered in **normalised object coordinates**: world positions minus the centre
  of their bounding box, divided by its longest side (:func:`normalization`, differentiable), so
  the object fits the unit cube [−0.5, 0.5]³ and renders are invariant to its size and position. Cameras look at the origin of that frame; world z stays up.
* **morph azimuth** α, elevation e, distance d put the eye at
  d · (cos e · sin α, −cos e · cos α, sin e): α = 0 is on −y, in front of a prior (which faces
  −y) and sees its face; α = 90 is on +x, which sees the object's left side.
* Camera axes are OpenGL's: x right, y up, z back (the camera looks down −z); image up is world
  up. ``world_to_clip = projection @ inverse(camera_to_world)`` with clip w = view depth.
* A diffusion prior that is conditioned on cameras converts them into its own convention
  (e.g. ``morph_diffusion.cameras`` for MVDream).

**Orthographic cameras** (:func:`orthographic_cameras`; the thesis' evaluation views, Fig. 5.1/5.2)
project in parallel along the view axis: clip = (x_cam / h, y_cam / h, z_ndc, 1) with h half the
image height in normalised object units, so w = 1 and the barycentrics of
:mod:`morph.render.barycentrics` are the plain affine ones (its formula is exact for any w > 0).
An image of an object is the same at any camera distance. A rasterizer orders fragments by w
(the ``Renderer`` protocol: depth = clip w), which is 1 everywhere here, so
:func:`raster_clip` hands it the same points in other homogeneous coordinates: every clip vector
scaled by w' = D² / (2D − d) (D the camera distance, d the point's view depth). Scaling a clip
vector does not move its NDC point, so coverage is unchanged; 1/w' = (2D − d)/D² is affine in d
and d is affine across a triangle's screen under a parallel projection, so the rasterizer's
perspective-correct depth (1 / interpolated 1/w) is exactly w' of the visible point, which grows
with d: the nearest surface wins, and w' ≈ d near the object keeps the silhouette antialiasing's
depth tolerance (a fraction of the view depth) meaningful. Points at d ≥ 2D would get w' <= 0
and be dropped; the object lies within ±0.87 of the origin, so any D >= 1 sees all of it.
"""

from __future__ import annotations

import torch

from ..errors import ConfigError, InvalidMeshError
from ..types import Cameras
from .config import CameraConfig

__all__ = [
    "NEAR",
    "FAR",
    "sample_cameras",
    "orbit_cameras",
    "orthographic_cameras",
    "raster_clip",
    "view_depth_from_raster",
    "normalization",
    "check_normalizable",
    "normalize_vertices",
    "project_to_clip",
    "ndc_focal",
]

#: clip planes of every projection, in normalised object units (the object lies within ±0.87)
NEAR = 0.01
FAR = 100.0


def ndc_focal(fov_y_deg: torch.Tensor) -> torch.Tensor:
    """NDC focal length 1 / tan(fov_y / 2) of a vertical field of view in degrees."""
    return 1.0 / torch.tan(torch.deg2rad(fov_y_deg) / 2)


def _as_views(value, num_views: int, name: str) -> torch.Tensor:
    tensor = torch.as_tensor(value, dtype=torch.float32).reshape(-1).cpu()
    if tensor.numel() == 1:
        tensor = tensor.expand(num_views)
    if tensor.numel() != num_views:
        raise ConfigError(f"camera {name} has {tensor.numel()} values for {num_views} views; "
                          "give one value or one per view")
    return tensor.clone()


def _camera_to_world(azimuth_deg: torch.Tensor, elevation_deg: torch.Tensor,
                     distance: torch.Tensor) -> torch.Tensor:
    """[V, 4, 4] poses with OpenGL axes looking at the origin (right = horizontal, up = +z side)."""
    azimuth = torch.deg2rad(azimuth_deg)
    elevation = torch.deg2rad(elevation_deg)
    ca, sa, ce, se = azimuth.cos(), azimuth.sin(), elevation.cos(), elevation.sin()
    zero = torch.zeros_like(ca)
    back = torch.stack([ce * sa, -ce * ca, se], dim=-1)
    # Written out rather than cross(forward, z_up) so that a top view (e = 90) is still defined.
    right = torch.stack([ca, sa, zero], dim=-1)
    up = torch.linalg.cross(back, right)
    pose = torch.eye(4).repeat(azimuth.shape[0], 1, 1)
    pose[:, :3, 0], pose[:, :3, 1], pose[:, :3, 2] = right, up, back
    pose[:, :3, 3] = back * distance[:, None]
    return pose


def _projection(fov_y_deg: torch.Tensor) -> torch.Tensor:
    """[V, 4, 4] OpenGL perspective projections of aspect 1 with planes ``NEAR`` and ``FAR``."""
    focal = ndc_focal(fov_y_deg)
    projection = torch.zeros(fov_y_deg.shape[0], 4, 4)
    projection[:, 0, 0] = focal
    projection[:, 1, 1] = focal
    projection[:, 2, 2] = (FAR + NEAR) / (NEAR - FAR)
    projection[:, 2, 3] = 2 * FAR * NEAR / (NEAR - FAR)
    projection[:, 3, 2] = -1.0
    return projection


def orbit_cameras(azimuth_deg, elevation_deg, fov_deg, distance,
                  device: torch.device | str = "cpu") -> Cameras:
    """Deterministic cameras on an orbit around the normalised object (turntables, tests).

    Args:
        azimuth_deg: V values (list or tensor), morph azimuths (0 = front on −y, 90 = on +x).
        elevation_deg, fov_deg, distance: one value for all views or V values; distance in
            normalised object units (the object fits the unit cube).
    """
    azimuth = _as_views(azimuth_deg, torch.as_tensor(azimuth_deg).numel(), "azimuth_deg")
    num_views = azimuth.numel()
    elevation = _as_views(elevation_deg, num_views, "elevation_deg")
    fov = _as_views(fov_deg, num_views, "fov_deg")
    dist = _as_views(distance, num_views, "distance")
    if not (0 < fov).all() or not (fov < 180).all():
        raise ConfigError(f"camera fov_deg must lie in (0, 180); got {fov.tolist()}")
    if not (dist > NEAR).all():
        raise ConfigError(f"camera distance must exceed the near plane {NEAR}; got {dist.tolist()}")
    camera_to_world = _camera_to_world(azimuth, elevation, dist)
    world_to_clip = _projection(fov) @ torch.linalg.inv(camera_to_world)
    cameras = Cameras(world_to_clip=world_to_clip, camera_to_world=camera_to_world, fov_y_deg=fov,
                      azimuth_deg=azimuth, elevation_deg=elevation, distance=dist)
    return cameras.to(device)


def _orthographic_projection(half_height: torch.Tensor) -> torch.Tensor:
    """[V, 4, 4] OpenGL orthographic projections (aspect 1, planes ``NEAR``, ``FAR``): clip w = 1."""
    projection = torch.zeros(half_height.shape[0], 4, 4)
    projection[:, 0, 0] = 1.0 / half_height
    projection[:, 1, 1] = 1.0 / half_height
    projection[:, 2, 2] = -2.0 / (FAR - NEAR)
    projection[:, 2, 3] = -(FAR + NEAR) / (FAR - NEAR)
    projection[:, 3, 3] = 1.0
    return projection


def orthographic_cameras(azimuth_deg, elevation_deg, half_height, distance=2.0,
                         device: torch.device | str = "cpu") -> Cameras:
    """Parallel-projection cameras on an orbit around the normalised object (thesis Fig. 5.1/5.2).

    Args:
        azimuth_deg: V morph azimuths (0 = front on −y, 90 = on +x); elevation_deg: one or V.
        half_height: one or V values, half the image height in normalised object units (the
            object's longest side is 1: ``0.5 · margin`` frames it with that margin).
        distance: one or V values >= 1, where the eye (and a camera light) sits; it does not
            change the image of the object (see the module docstring).
    """
    azimuth = _as_views(azimuth_deg, torch.as_tensor(azimuth_deg).numel(), "azimuth_deg")
    num_views = azimuth.numel()
    elevation = _as_views(elevation_deg, num_views, "elevation_deg")
    half = _as_views(half_height, num_views, "half_height")
    dist = _as_views(distance, num_views, "distance")
    if not (half > 0).all():
        raise ConfigError(f"orthographic half_height must be > 0; got {half.tolist()}")
    if not (dist >= 1.0).all():
        raise ConfigError(f"orthographic camera distance must be >= 1 (the object lies within 0.87 of the "
                          f"origin); got {dist.tolist()}")
    camera_to_world = _camera_to_world(azimuth, elevation, dist)
    world_to_clip = _orthographic_projection(half) @ torch.linalg.inv(camera_to_world)
    cameras = Cameras(world_to_clip=world_to_clip, camera_to_world=camera_to_world,
                      fov_y_deg=torch.zeros(num_views), azimuth_deg=azimuth, elevation_deg=elevation,
                      distance=dist, ortho_half_height=half)
    return cameras.to(device)


def _ortho_view_depth(verts_clip: torch.Tensor) -> torch.Tensor:
    """[V, N] view depth d of orthographic clip coordinates (inverse of the projection's z row)."""
    return ((FAR - NEAR) * verts_clip[..., 2] + (FAR + NEAR)) / 2


def raster_clip(verts_clip: torch.Tensor, cameras: Cameras) -> torch.Tensor:
    """The clip coordinates to hand a rasterizer: ``verts_clip`` itself for pinhole cameras; for
    orthographic ones the same points with w' = D² / (2D − d) (module docstring), differentiable.

    Args:
        verts_clip: [V, N, 4] from :func:`project_to_clip` with ``cameras.world_to_clip``.
    """
    if not cameras.is_orthographic:
        return verts_clip
    distance = cameras.distance.to(device=verts_clip.device, dtype=verts_clip.dtype)[:, None]
    weight = distance ** 2 / (2 * distance - _ortho_view_depth(verts_clip))
    return verts_clip * weight[..., None]


def view_depth_from_raster(depth: torch.Tensor, cameras: Cameras) -> torch.Tensor:
    """A raster's depth [V, H, W] (w of :func:`raster_clip`'s coordinates) -> view depth d (+inf stays)."""
    if not cameras.is_orthographic:
        return depth
    distance = cameras.distance.to(device=depth.device, dtype=depth.dtype)[:, None, None]
    return torch.where(torch.isfinite(depth), 2 * distance - distance ** 2 / depth, depth)


def _uniform(bounds, generator: torch.Generator, name: str) -> float:
    low, high = (float(b) for b in bounds)
    if high < low:
        raise ConfigError(f"camera.{name} range {list(bounds)} is reversed; write [low, high]")
    return low + (high - low) * float(torch.rand((), generator=generator))


def sample_cameras(config: CameraConfig, generator: torch.Generator,
                   device: torch.device | str = "cpu") -> Cameras:
    """The thesis' random views (§5.1), in groups of ``views_per_group`` views.

    Within a group the views share one fov ~ U(config.fov_deg), one elevation ~
    U(config.elevation_deg) and one distance = object_radius · ndc_focal(fov) · U(config.distance_factor);
    the first azimuth is U(−180, 180) and the others follow at 360 / group steps (90° for 4 views).
    Each group draws its own (as MVDream-threestudio's batch of several objects' 4 views does), so
    ``num_views: 8`` is two 4-view groups, each spanning the full circle. A group is
    min(num_views, views_per_group) views; views of one group are contiguous.
    Draws come from ``generator`` on the CPU, so a seed gives the same views on every device.
    """
    if config.num_views < 1:
        raise ConfigError(f"camera.num_views must be >= 1; got {config.num_views}")
    if config.views_per_group < 1:
        raise ConfigError(f"camera.views_per_group must be >= 1; got {config.views_per_group}")
    group = min(config.num_views, config.views_per_group)
    if config.num_views % group:
        raise ConfigError(f"camera.num_views={config.num_views} is not a whole number of "
                          f"camera.views_per_group={group} view groups; use a multiple of {group}")
    steps = torch.arange(group, dtype=torch.float32) * (360.0 / group)
    azimuths, elevations, fovs, distances = [], [], [], []
    for _ in range(config.num_views // group):
        fov = _uniform(config.fov_deg, generator, "fov_deg")
        elevation = _uniform(config.elevation_deg, generator, "elevation_deg")
        factor = _uniform(config.distance_factor, generator, "distance_factor")
        first = _uniform((-180.0, 180.0), generator, "azimuth")
        azimuths.append(torch.remainder(first + steps + 180.0, 360.0) - 180.0)
        focal = float(ndc_focal(torch.tensor(fov)))
        elevations += [elevation] * group
        fovs += [fov] * group
        distances += [config.object_radius * focal * factor] * group
    return orbit_cameras(torch.cat(azimuths), elevations, fovs, distances, device)


def normalization(verts: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Centre and scale that map an object into the unit cube, differentiable in the vertices.

    The gradient flows through both (to the extreme vertices of the bounding box), so that a
    render of ``normalize_vertices(verts, *normalization(verts))`` is exactly invariant to a
    uniform scale and a translation of ``verts``, and so is its gradient: no image loss can move
    a coefficient that only scales or shifts the shape (detached, the next step's normalisation
    would hide such a move and those coefficients would drift; ``tests/render/test_scale_invariance.py``).
    Pass detached vertices for a detached frame.

    Args:
        verts: [N, 3] or [V, N, 3], world frame.
    Returns:
        center: [3] (or [V, 3]) bounding-box centre; scale: [] (or [V]) longest side, so that
        ``normalised = (world − center) / scale`` lies in [−0.5, 0.5]³.
    """
    if verts.shape[-1] != 3 or verts.dim() not in (2, 3) or verts.shape[-2] == 0:
        raise InvalidMeshError(f"vertices must be [N, 3] or [V, N, 3] with N > 0; got {tuple(verts.shape)}")
    low, high = verts.amin(dim=-2), verts.amax(dim=-2)
    scale = (high - low).amax(dim=-1)
    if verts.device.type in CHECKED_ON_HOST:
        check_normalizable(verts, scale)
    return (low + high) / 2, scale


#: devices whose vertices :func:`normalization` checks on every call: reading a CPU tensor costs
#: nothing, while on an accelerator each check would make the host wait for the device (twice a
#: step). There the run checks its prior's vertices once when the session is built
#: (``morph.run.session``), and a vertex that turns non-finite later cannot reach the outputs:
#: NaN/inf propagate through the bounding box (``amin``/``amax`` propagate NaN) and a zero extent
#: divides 0 by 0, so every normalised vertex and the vertices' gradient are non-finite, the
#: step's finiteness flag skips the update (``RunState.step_if_finite``), and after
#: ``run.max_consecutive_skipped`` such steps the run stops (``tests/bench/test_syncs.py``).
CHECKED_ON_HOST = ("cpu",)


def check_normalizable(verts: torch.Tensor, scale: torch.Tensor | None = None) -> None:
    """Raise ``InvalidMeshError`` unless ``verts`` ([N, 3] or [V, N, 3]) are finite with a non-zero
    extent. On an accelerator this reads two values from the device (a host sync each)."""
    if not torch.isfinite(verts.detach()).all():
        raise InvalidMeshError("vertices contain NaN or infinite values; check the shape coefficients")
    if scale is None:
        scale = (verts.amax(dim=-2) - verts.amin(dim=-2)).amax(dim=-1)
    if (scale.detach() <= 0).any():
        raise InvalidMeshError("all vertices coincide (zero extent); the mesh cannot be normalised")


def normalize_vertices(verts: torch.Tensor, center: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """``(verts − center) / scale`` for [N, 3] with [3], [] or [V, N, 3] with [V, 3], [V]."""
    if verts.dim() == 3:
        return (verts - center[:, None, :]) / scale.reshape(-1, 1, 1)
    return (verts - center) / scale


def project_to_clip(verts: torch.Tensor, world_to_clip: torch.Tensor) -> torch.Tensor:
    """Homogeneous clip coordinates of normalised vertices.

    Args:
        verts: [N, 3] (shared by all views) or [V, N, 3], normalised object coordinates.
        world_to_clip: [V, 4, 4].
    Returns:
        verts_clip: [V, N, 4] in the dtype of ``verts``; w = view depth.
    """
    matrix = world_to_clip.to(device=verts.device, dtype=verts.dtype)
    linear, offset = matrix[:, :, :3], matrix[:, :, 3]
    if verts.dim() == 2:
        return torch.einsum("nk,vck->vnc", verts, linear) + offset[:, None, :]
    return torch.einsum("vnk,vck->vnc", verts, linear) + offset[:, None, :]
