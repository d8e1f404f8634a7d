"""Lambertian shading with a random point light, and the per-step random conditions (thesis §4.3).

shading = ambient + diffuse · max(0, n · l̂), l̂ = normalise(light − x_pos), with white light.
Each step renders in one of three modes (:data:`SHADING_MODES`), drawn as threestudio's
``diffuse-with-point-light`` material does: "albedo" (the albedo alone) with probability
1 − ``diffuse_probability``, else "textureless" (shading alone) with probability
``textureless_probability``, else "diffuse" (shading ⊙ albedo) — 25 / 37.5 / 37.5 % by default.
Shading is what stops SDS from painting geometry into the texture.
With probability ``random_background_probability`` the background is one random uniform colour
instead of the background field. Both coins are tossed once per step, for all its views, so
the views of one multi-view batch stay consistent.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ..errors import ConfigError
from ..types import Cameras
from .. import kernels
from ..kernels import lambertian_shading, vertex_normals as vertex_normals_kernel
from .config import ShadingConfig

__all__ = ["PointLights", "ViewConditions", "SHADING_MODES", "camera_lights", "sample_view_conditions",
           "vertex_normals", "lambertian"]

#: a step's shading modes, in threestudio's names
SHADING_MODES = ("albedo", "textureless", "diffuse")


@dataclass(frozen=True, eq=False)
class PointLights:
    """One white point light per view.

    Attributes:
        position: [V, 3] normalised object coordinates (the frame of ``Cameras``).
        ambient, diffuse: light intensities (l_a, l_p).
    """

    position: torch.Tensor
    ambient: float = 0.3
    diffuse: float = 0.7


@dataclass(frozen=True, eq=False)
class ViewConditions:
    """The random choices of one step: light, textureless coin, background colour.

    Attributes:
        light: point lights near the cameras (ambient 1, diffuse 0 in "albedo" mode, so that
            shading is 1 and the render is the albedo itself).
        textureless: render shading alone (no albedo) for every view of the step.
        background_color: [3] in [0, 1], or None to use the background field.
        mode: the step's shading mode, one of :data:`SHADING_MODES`.
    """

    light: PointLights
    textureless: bool
    background_color: torch.Tensor | None
    mode: str = "diffuse"


def camera_lights(cameras: Cameras, ambient: float = 0.3, diffuse: float = 0.7) -> PointLights:
    """Lights placed exactly at the cameras (deterministic; turntables and tests)."""
    return PointLights(position=cameras.eye_world.clone(), ambient=ambient, diffuse=diffuse)


def sample_view_conditions(config: ShadingConfig, cameras: Cameras, generator: torch.Generator,
                           object_radius: float = 0.5) -> ViewConditions:
    """Draw a step's light, ambient/diffuse split, textureless coin and background (MVDream-threestudio's law).

    One draw per step, shared by its views (as MVDream-threestudio draws per object): a
    perturbation n ~ N(0, light_position_perturb²·I) and a distance r ~ U(light_distance_range),
    both in units of ``object_radius`` (threestudio's scene radius); each view's light sits at
    ``object_radius · r · normalise(eye / object_radius + n)``. With ``soft_shading`` the diffuse
    share is U(0, 1) and ambient = 1 − diffuse; otherwise the fixed ``ambient``/``diffuse``.
    The shading mode follows the module docstring (one diffuse coin, then one textureless coin).
    Always draws the same number of values from ``generator`` (on the CPU), whatever the coins
    and switches say, so that the stream of later draws does not depend on them.
    """
    low, high = (float(v) for v in config.light_distance_range)
    if not 0 < low <= high:
        raise ConfigError(f"shading.light_distance_range={list(config.light_distance_range)} must be "
                          f"[low, high] with 0 < low <= high (units of camera.object_radius)")
    perturbation = torch.randn(3, generator=generator) * float(config.light_position_perturb)
    for name in ("diffuse_probability", "textureless_probability"):
        if not 0.0 <= float(getattr(config, name)) <= 1.0:
            raise ConfigError(f"shading.{name}={getattr(config, name)} is not a probability; give a value in [0, 1]")
    distance_draw, share_draw, textureless_coin, background_coin, diffuse_coin = \
        torch.rand(5, generator=generator).tolist()
    color = torch.rand(3, generator=generator)
    device = cameras.camera_to_world.device
    eye = cameras.eye_world / object_radius
    direction = torch.nn.functional.normalize(eye + perturbation.to(device), dim=-1, eps=1e-12)
    distance = object_radius * (low + (high - low) * distance_draw)
    if config.soft_shading:
        ambient, diffuse = 1.0 - share_draw, share_draw
    else:
        ambient, diffuse = float(config.ambient), float(config.diffuse)
    # threestudio: `if random() > diffuse_prob: albedo; elif random() < textureless_prob: textureless`
    if diffuse_coin >= config.diffuse_probability:
        mode, ambient, diffuse = "albedo", 1.0, 0.0
    elif textureless_coin < config.textureless_probability:
        mode = "textureless"
    else:
        mode = "diffuse"
    light = PointLights(position=direction * distance, ambient=ambient, diffuse=diffuse)
    random_background = background_coin < config.random_background_probability
    return ViewConditions(light=light, textureless=mode == "textureless",
                          background_color=color.to(device) if random_background else None, mode=mode)


def vertex_normals(verts: torch.Tensor, triangles: torch.Tensor) -> torch.Tensor:
    """Area-weighted unit vertex normals of [N, 3] or [V, N, 3] vertices (counter-clockwise = outside).

    On the CPU these formulas run as compiled loops with their gradient (:mod:`morph.kernels.vertex_normals`).
    """
    return kernels.dispatch("vertex_normals", verts, triangles)


def _vertex_normals_cpu(verts: torch.Tensor, triangles: torch.Tensor) -> torch.Tensor:
    batched = vertex_normals_kernel.vertex_normals_cpu(verts if verts.dim() == 3 else verts[None], triangles)
    return batched if verts.dim() == 3 else batched[0]


def _vertex_normals_reference(verts: torch.Tensor, triangles: torch.Tensor) -> torch.Tensor:
    # [..., F, 3, 3]; index_select, whose backward is an index_add (advanced indexing's is an
    # accumulating index_put): same values, 25 % less time forward + backward on the CPU
    corners = verts.index_select(-2, triangles.reshape(-1)).unflatten(-2, (triangles.shape[0], 3))
    c0, c1, c2 = corners.unbind(-2)  # unbind's backward is one stack, not three zero-filled selects
    face_normals = torch.linalg.cross(c1 - c0, c2 - c0)
    normals = torch.zeros_like(verts)
    repeated = face_normals.unsqueeze(-2).expand(*face_normals.shape[:-1], 3, 3)
    index = triangles.reshape(-1)
    normals = normals.index_add(-2, index, repeated.reshape(*verts.shape[:-2], -1, 3))
    return torch.nn.functional.normalize(normals, dim=-1, eps=1e-20)


def lambertian(normals: torch.Tensor, points: torch.Tensor, light_position: torch.Tensor,
               eye: torch.Tensor, ambient: float, diffuse: float, view: torch.Tensor | None = None) -> torch.Tensor:
    """[P, 1] shading at surface points; normals turned toward the eye (two-sided surfaces).

    Args:
        normals: [P, 3] interpolated normals (need not be unit); points: [P, 3];
        light_position, eye: [P, 3] per point, or [V, 3] per view with ``view`` [P] (int64) the
            view of each point. All in one frame.

    On the CPU (constant light and eye) these formulas run as compiled loops (:mod:`morph.kernels.lambertian_shading`),
    which read a point's view's light and eye in place (no [P, 3] copies).
    """
    return kernels.dispatch("lambertian_shading", normals, points, light_position, eye, ambient, diffuse, view)


def _lambertian_reference(normals: torch.Tensor, points: torch.Tensor, light_position: torch.Tensor,
                          eye: torch.Tensor, ambient: float, diffuse: float,
                          view: torch.Tensor | None = None) -> torch.Tensor:
    if view is not None:
        light_position, eye = light_position.index_select(0, view), eye.index_select(0, view)
    normals = torch.nn.functional.normalize(normals, dim=-1, eps=1e-20)
    facing = ((eye - points) * normals).sum(-1, keepdim=True)
    normals = torch.where(facing < 0, -normals, normals)
    to_light = torch.nn.functional.normalize(light_position - points, dim=-1, eps=1e-20)
    return ambient + diffuse * (normals * to_light).sum(-1, keepdim=True).clamp(min=0)


def _vertex_normals_case() -> kernels.KernelCase:
    """The probe mesh and a scaled, jittered copy as two views."""
    from .meshes import probe_mesh
    from .probe_scene import seeded

    verts, topology = probe_mesh(3, 2)
    views = torch.stack([verts, verts * 1.1 + 0.01 * torch.randn(verts.shape, generator=seeded(5))])
    return kernels.KernelCase(args=(views.float().requires_grad_(True), topology.triangles), grad=(0,),
                              rtol=1e-4, atol=1e-5)


def _lambertian_shading_case() -> kernels.KernelCase:
    """Points of 3 views with their view's light and eye; normals facing either way (the flip)."""
    from .probe_scene import seeded

    generator = seeded(6)
    normals = torch.randn(500, 3, generator=generator).requires_grad_(True)
    points = (torch.randn(500, 3, generator=generator) * 0.3).requires_grad_(True)
    light, eye = torch.randn(3, 3, generator=generator) * 2, torch.randn(3, 3, generator=generator) * 3
    view = torch.randint(0, 3, (500,), generator=generator)
    return kernels.KernelCase(args=(normals, points, light, eye, 0.3, 0.7, view), grad=(0, 1), rtol=1e-4,
                              atol=1e-5)


kernels.register(kernels.Kernel(
    "vertex_normals", reference=_vertex_normals_reference, cpu=_vertex_normals_cpu,
    case=_vertex_normals_case, modules=("morph.kernels.vertex_normals",)))
kernels.register(kernels.Kernel(
    "lambertian_shading", reference=_lambertian_reference, cpu=lambertian_shading.lambertian_cpu,
    # the compiled backward has no gradient for the light and the eye
    serves=lambda normals, points, light, eye, *rest: kernels.same_float(normals, points, light, eye)
    and not (light.requires_grad or eye.requires_grad),
    case=_lambertian_shading_case, modules=("morph.kernels.lambertian_shading",)))
