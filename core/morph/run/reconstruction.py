"""The image-reconstruction objective: fit the prior and the albedo field to views with known cameras.

It stands in for a diffusion prior (``run.objective=reconstruction``, ``run.reference=FOLDER``),
so the whole differentiable path — pixels → field and shading → vertices → coefficients — can be
exercised without diffusion weights, and users with reference renders can fit a prior to them.

A reference folder (written by :func:`write_reference`) holds::

    cameras.json   format "morph-reference"; resolution; background rgb; light (ambient, diffuse,
                   one position per view); object center [3] and scale (world → the normalised
                   frame the cameras live in); per view its image name and camera matrices
    view_000.png … RGBA: rgb composited over the background, alpha = antialiased coverage

Cameras are stored in the normalised frame of the *reference* shape, and that frame stays fixed
during the fit: otherwise normalising each step's shape would hide its size and position.
:func:`render_views` renders in that fixed frame (``StepViews.frame``) while the albedo field
is still queried in the current shape's own normalised coordinates; :func:`reframe` re-expresses
cameras and lights in another normalised frame (a similarity transform changes neither the
projected image nor the Lambertian shading).

Loss per step over all V views: ``mean((rgb − rgb_ref)²)`` (or ``|·|`` with
``run.reconstruction_loss=l1``) ``+ run.mask_weight · mean((alpha − alpha_ref)²)``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..atomic import write_json
from ..errors import ConfigError
from ..owned_folder import FolderKind, replace_folder
from ..render.cameras import normalization
from ..render.pipeline import RenderedViews, render_views
from ..render.shading import PointLights, ViewConditions, camera_lights
from ..types import Cameras
from .config import ReconstructionLoss
from .objective import StepLoss, StepViews
from .randomness import RunGenerators
from .resolve import section_config

__all__ = ["REFERENCE_FORMAT", "Reference", "load_reference", "write_reference", "reframe",
           "ReconstructionObjective"]

REFERENCE_FORMAT = "morph-reference"
#: what ``overwrite`` may replace: a reference folder written here, holding only its views and cameras.json
REFERENCE_FOLDER = FolderKind("reference", ("view_*.png", "cameras.json"), legacy_proof="cameras.json",
                              what="reference folder")
_CAMERA_FIELDS = ("world_to_clip", "camera_to_world", "fov_y_deg", "azimuth_deg", "elevation_deg", "distance")
_LOSSES = tuple(ReconstructionLoss)


@dataclass(frozen=True, eq=False)
class Reference:
    """Views of one object with known cameras.

    Attributes:
        cameras: V cameras in the normalised frame of the reference shape.
        rgb: [V, 3, R, R] float32 in [0, 1]; alpha: [V, 1, R, R] float32 in [0, 1].
        light: point lights (positions in the same normalised frame).
        background: [3] rgb the views were composited over.
        center: [3] and scale: [] — that frame: normalised = (world − center) / scale.
        metadata: what the writer recorded (e.g. the true coefficients, for evaluation).
    """

    cameras: Cameras
    rgb: torch.Tensor
    alpha: torch.Tensor
    light: PointLights
    background: torch.Tensor
    center: torch.Tensor
    scale: torch.Tensor
    metadata: dict = field(default_factory=dict)

    @property
    def resolution(self) -> int:
        return int(self.rgb.shape[-1])

    def to(self, device: torch.device | str) -> "Reference":
        light = PointLights(self.light.position.to(device), self.light.ambient, self.light.diffuse)
        return Reference(self.cameras.to(device), self.rgb.to(device), self.alpha.to(device), light,
                         self.background.to(device), self.center.to(device), self.scale.to(device), self.metadata)


def reframe(cameras: Cameras, light: PointLights, source: tuple[torch.Tensor, torch.Tensor],
            target: tuple[torch.Tensor, torch.Tensor]) -> tuple[Cameras, PointLights]:
    """Cameras and lights of normalised frame ``source`` (center, scale) expressed in frame ``target``.

    A point p_t of the target frame is p_s = (scale_t · p_t + center_t − center_s) / scale_s in the
    source frame, so ``world_to_clip_t = world_to_clip_s @ M`` gives exactly the same clip
    coordinates; eyes and lights move by the inverse map, rotations and fields of view stay.
    """
    (center_s, scale_s), (center_t, scale_t) = source, target
    device = cameras.world_to_clip.device
    center_s, scale_s, center_t, scale_t = (torch.as_tensor(v, dtype=torch.float32, device=device)
                                            for v in (center_s, scale_s, center_t, scale_t))
    to_source = torch.eye(4, device=device)
    to_source[:3, :3] *= scale_t / scale_s
    to_source[:3, 3] = (center_t - center_s) / scale_s

    def to_target(points: torch.Tensor) -> torch.Tensor:
        return (points * scale_s + center_s - center_t) / scale_t

    camera_to_world = cameras.camera_to_world.clone()
    camera_to_world[:, :3, 3] = to_target(cameras.camera_to_world[:, :3, 3])
    moved = Cameras(world_to_clip=cameras.world_to_clip @ to_source, camera_to_world=camera_to_world,
                    fov_y_deg=cameras.fov_y_deg, azimuth_deg=cameras.azimuth_deg,
                    elevation_deg=cameras.elevation_deg, distance=cameras.distance * scale_s / scale_t,
                    ortho_half_height=None if cameras.ortho_half_height is None
                    else cameras.ortho_half_height * scale_s / scale_t)
    return moved, PointLights(to_target(light.position.to(device)), light.ambient, light.diffuse)


def _to_uint8(image: torch.Tensor) -> np.ndarray:
    """[C, H, W] in [0, 1] -> [H, W, C] uint8."""
    return (image.detach().clamp(0, 1).permute(1, 2, 0).cpu().numpy() * 255.0 + 0.5).astype(np.uint8)


def write_reference(folder: str | Path, prior, coefficients: torch.Tensor, cameras: Cameras, renderer,
                    resolution: int, albedo=None, light: PointLights | None = None,
                    background: tuple[float, float, float] = (1.0, 1.0, 1.0), overwrite: bool = False,
                    metadata: dict | None = None) -> Path:
    """Render ``prior`` at ``coefficients`` [K] into a reference folder (atomically).

    Args:
        cameras: V cameras in the normalised frame of this shape (``orbit_cameras``, ``sample_cameras``).
        albedo: what ``render_views`` accepts — e.g. ``TextureAlbedo.from_topology(topology, textures)``,
            an ``AlbedoField``, or None (white).
        light: point lights in that frame; None puts one at each camera.
        metadata: extra facts stored in cameras.json (the true coefficients are always stored).
    """
    from PIL import Image

    device = prior.bounds[0].device
    coefficients = torch.as_tensor(coefficients, dtype=torch.float32, device=device).reshape(-1)
    background_rgb = torch.tensor(background, dtype=torch.float32, device=device)
    with torch.no_grad():
        verts_world = prior.vertices(coefficients[None])[0]
        center, scale = normalization(verts_world)
        light = light if light is not None else camera_lights(cameras.to(device))
        rendered = render_views(verts_world, prior.topology, cameras, renderer, (resolution, resolution),
                                albedo=albedo, background=background_rgb, light=light)
    views = []
    with replace_folder(folder, REFERENCE_FOLDER, overwrite=overwrite) as tmp:
        for index in range(cameras.num_views):
            name = f"view_{index:03d}.png"
            rgba = torch.cat([rendered.rgb[index], rendered.alpha[index]])
            Image.fromarray(_to_uint8(rgba), mode="RGBA").save(tmp / name)
            views.append({"image": name, **{key: getattr(cameras, key)[index].cpu().tolist()
                                            for key in _CAMERA_FIELDS}})
        document = {"format": REFERENCE_FORMAT, "format_version": 1, "resolution": int(resolution),
                    "background": list(background), "object": {"center": center.cpu().tolist(),
                                                               "scale": float(scale)},
                    "light": {"ambient": light.ambient, "diffuse": light.diffuse,
                              "position": light.position.cpu().tolist()},
                    "metadata": {"prior": getattr(prior, "name", ""), "prior_version": str(getattr(prior, "version", "")),
                                 "coefficients": coefficients.cpu().tolist(), **(metadata or {})},
                    "views": views}
        write_json(tmp / "cameras.json", document)
    return Path(folder)


def load_reference(folder: str | Path) -> Reference:
    """Read a reference folder; a missing or malformed one is a ``ConfigError`` naming the file."""
    from PIL import Image

    folder = Path(folder)
    path = folder / "cameras.json"
    hint = "write one with morph.run.reconstruction.write_reference, or point run.reference at it"
    if not path.is_file():
        raise ConfigError(f"run.reference={str(folder)!r} has no cameras.json; {hint}")
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
        if document.get("format") != REFERENCE_FORMAT:
            raise ValueError(f"format is {document.get('format')!r}, not {REFERENCE_FORMAT!r}")
        views = document["views"]
        cameras = Cameras(**{key: torch.tensor([view[key] for view in views], dtype=torch.float32)
                             for key in _CAMERA_FIELDS})
        light = PointLights(torch.tensor(document["light"]["position"], dtype=torch.float32),
                            float(document["light"]["ambient"]), float(document["light"]["diffuse"]))
        center = torch.tensor(document["object"]["center"], dtype=torch.float32)
        scale = torch.tensor(float(document["object"]["scale"]))
        background = torch.tensor(document["background"], dtype=torch.float32)
        images = []
        for view in views:
            with Image.open(folder / view["image"]) as image:
                images.append(np.asarray(image.convert("RGBA"), dtype=np.float32) / 255.0)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"reference {path} is malformed ({exc}); {hint}") from exc
    if not views or len({image.shape for image in images}) != 1 or images[0].shape[0] != images[0].shape[1]:
        raise ConfigError(f"reference {folder} needs one or more square views of one size; "
                          f"got {[image.shape[:2] for image in images]}")
    stack = torch.from_numpy(np.stack(images)).permute(0, 3, 1, 2).contiguous()
    return Reference(cameras=cameras, rgb=stack[:, :3], alpha=stack[:, 3:], light=light, background=background,
                     center=center, scale=scale, metadata=document.get("metadata", {}))


class ReconstructionObjective:
    """Fit renders to a :class:`Reference` (see the module docstring for the loss): an
    :class:`~morph.run.objective.Objective` whose views are the reference's, every step."""

    uses_background_field = False

    def __init__(self, reference: Reference, config, device: torch.device) -> None:
        run = section_config(config, "run")
        if run.reconstruction_loss not in _LOSSES:
            raise ConfigError(f"run.reconstruction_loss={run.reconstruction_loss!r} is not one of "
                              f"{', '.join(_LOSSES)}")
        self.reference = reference.to(device)
        self.loss_kind = run.reconstruction_loss
        self.mask_weight = run.mask_weight

    def views(self, step: int, generators: RunGenerators, verts_world: torch.Tensor) -> StepViews:
        reference = self.reference
        # the reference frame stays fixed, so the fit sees the shape's size and position
        return StepViews(cameras=reference.cameras, resolution=reference.resolution,
                         conditions=ViewConditions(light=reference.light, textureless=False,
                                                   background_color=reference.background),
                         frame=(reference.center, reference.scale))

    def loss(self, rendered: RenderedViews, views: StepViews, step: int, generators: RunGenerators) -> StepLoss:
        difference = rendered.rgb - self.reference.rgb
        color = difference.square().mean() if self.loss_kind == "l2" else difference.abs().mean()
        mask = (rendered.alpha - self.reference.alpha).square().mean()
        return StepLoss(loss=color + self.mask_weight * mask, t=[])
