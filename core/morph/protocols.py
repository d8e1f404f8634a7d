"""The four plugin protocols. A plugin is a class registered under an entry point.

Every plugin class has class-level ``name``, ``api_version`` (== ``morph.API_VERSION``),
``description`` and a nested dataclass ``Config`` whose fields are the plugin's typed defaults
(omegaconf merges the user's configuration into it). The core constructs a plugin as
``PluginClass(config)`` where ``config`` is an instance of ``PluginClass.Config``, and
``device`` is a field of the config where it matters.

Two optional capabilities are protocols of their own: ``RiggedPrior`` (a prior with ``joints``);
whether a given prior is rigged is answered by :func:`is_rigged`, everywhere; and
``HumanoidPrior`` (a rigged prior that names its rig, its rest pose and maps the standard
humanoid bones onto its joints), answered by :func:`is_humanoid`; and ``MaterialPrior`` (a
prior that names the roughness and metalness of its surface regions), answered by
:func:`material_regions_of`, which gives every other prior morph's default. The others are
data, not protocols: expression targets are ``topology.expression_names``/``expression_deltas``,
and a multi-view diffusion prior is one with ``num_views > 1``.
"""

from __future__ import annotations

from typing import Any, ClassVar, Mapping, Protocol, Sequence, runtime_checkable

import torch

from .types import Cameras, MaterialRegions, MeshTopology, NoisePrediction, PromptEmbedding, RasterOutput

__all__ = [
    "API_VERSION",
    "Plugin",
    "GeometricPrior",
    "RiggedPrior",
    "HumanoidPrior",
    "MaterialPrior",
    "Renderer",
    "DiffusionPrior",
    "CountsPromptTokens",
    "EncodesPromptBatch",
    "Metric",
    "is_rigged",
    "is_humanoid",
    "material_regions_of",
]

API_VERSION = 1


@runtime_checkable
class Plugin(Protocol):
    name: ClassVar[str]
    api_version: ClassVar[int]
    description: ClassVar[str]
    Config: ClassVar[type]


@runtime_checkable
class GeometricPrior(Plugin, Protocol):
    """A 3D morphable model: coefficients -> vertices of one fixed topology.

    ``vertices(coeffs)``: coeffs [B, K] float32 (the *bounded* coefficients σ(z), not z) ->
    [B, N, 3] float32, world frame (z-up, metres, facing −y), differentiable w.r.t. coeffs.
    ``bounds``: (a, b), each [K] float32, a < 0 < b; the core's box activation maps z into it.
    """

    topology: MeshTopology
    num_coefficients: int
    bounds: tuple[torch.Tensor, torch.Tensor]
    prompt_template: str
    version: str  # identifies the prior data (e.g. a hash of the prior file)

    def vertices(self, coeffs: torch.Tensor) -> torch.Tensor: ...


@runtime_checkable
class RiggedPrior(GeometricPrior, Protocol):
    """A prior whose skeleton follows the shape: joints(coeffs [B, K]) -> [B, J, 3] world."""

    def joints(self, coeffs: torch.Tensor) -> torch.Tensor: ...


@runtime_checkable
class HumanoidPrior(RiggedPrior, Protocol):
    """A rigged prior whose skeleton is a humanoid's (optional for third-party priors).

    * ``rig``: the rig's name (``"game_engine"``, ``"cmu_mb"``, ``"anny"``, …).
    * ``rest_pose``: ``"T"`` or ``"A"``, the arms' direction at rest.
    * ``humanoid_bones``: standard humanoid bone name (VRM 1.0 / Unity: ``hips``,
      ``leftUpperLeg``, …, :data:`morph.rigs.humanoid.HUMANOID_BONES`) -> a joint name of
      ``topology.joint_names``. ``morph.testing`` checks the map where a prior has one.
    """

    rig: str
    rest_pose: str
    humanoid_bones: Mapping[str, str]


@runtime_checkable
class MaterialPrior(GeometricPrior, Protocol):
    """A prior that knows what its surface is made of (optional for every prior).

    ``material_regions()`` -> :class:`~morph.types.MaterialRegions` (region names, roughness and
    metalness per region, the region of every source polygon), or None when the data it reads
    are not there (the default is used then). Called once per export, after the prior is built;
    it may read files. A prior without the method gets :meth:`MaterialRegions.uniform`
    (MPFB2's skin roughness 0.45, metalness 0) through :func:`material_regions_of`.
    """

    def material_regions(self) -> MaterialRegions | None: ...


@runtime_checkable
class Renderer(Plugin, Protocol):
    """A rasterizer: triangle id and depth per pixel centre; no gradients.

    ``rasterize(verts_clip [V, N, 4] float32, triangles [F, 3] int64, resolution (H, W))``.
    Triangles with any corner at w <= 0 are dropped (no near-plane clipping).
    ``cull_backfaces``: when True, clockwise-in-screen triangles are skipped (closed meshes).
    """

    def rasterize(self, verts_clip: torch.Tensor, triangles: torch.Tensor,
                  resolution: tuple[int, int], cull_backfaces: bool = False) -> RasterOutput: ...


@runtime_checkable
class DiffusionPrior(Plugin, Protocol):
    """A frozen text-to-image (or multi-view) diffusion model used as the critic.

    The core owns SDS: timestep schedule, weighting, CFG. A prior only encodes and predicts.

    * ``num_views``: 1 (views scored independently) or 4 (multi-view model; batches are groups
      of 4 views of one object).
    * ``resolution``: image side in pixels the model expects (renders are resized to it).
    * ``alphas_cumprod``: [T] float32, ᾱ_t of the model's training schedule.
    * ``prediction_type``: "epsilon" or "v_prediction".
    * ``encode_images(rgb [B, 3, H, W] in [0, 1])`` -> latents [B, C, h, w], differentiable.
    * ``predict_noise(latents_t [B, C, h, w], t [B] int64, embedding, cameras | None)`` ->
      ``NoisePrediction`` (raw model outputs of both CFG branches).
    """

    num_views: int
    resolution: int
    alphas_cumprod: torch.Tensor
    prediction_type: str

    def encode_prompt(self, prompt: str, negative_prompt: str = "") -> PromptEmbedding: ...

    def encode_images(self, rgb: torch.Tensor) -> torch.Tensor: ...

    def predict_noise(self, latents_t: torch.Tensor, t: torch.Tensor,
                      embedding: PromptEmbedding, cameras: Cameras | None = None) -> NoisePrediction: ...


@runtime_checkable
class CountsPromptTokens(Protocol):
    """Optional capability of a ``DiffusionPrior`` whose text encoder reads a bounded number of tokens.

    Its ``encode_prompt`` fills ``PromptEmbedding.token_counts`` and ``token_limit`` from the one
    tokenisation it does; ``text_encoder_name`` names the encoder in messages. The run prints one
    note per text that is cut (``morph.run.prompts.PromptConditioning.too_long``) from those counts,
    without tokenising any text again.
    """

    text_encoder_name: str


@runtime_checkable
class EncodesPromptBatch(Protocol):
    """Optional capability of a ``DiffusionPrior`` that encodes several prompts in one call.

    ``encode_prompts(prompts, negative_prompt)`` returns one ``PromptEmbedding`` per prompt, as
    ``encode_prompt(prompt, negative_prompt)`` would, but tokenises and encodes the negative prompt
    once for all of them (one text-encoder batch). A run with view-dependent prompts (the prompt and
    its four view variants) uses it when the prior has it, and calls ``encode_prompt`` per text otherwise.
    """

    def encode_prompts(self, prompts: Sequence[str], negative_prompt: str = "") -> list[PromptEmbedding]: ...


@runtime_checkable
class Metric(Plugin, Protocol):
    """Scores views of one object against a prompt.

    ``score(views [V, 3, H, W] float in [0, 1], prompt) -> float`` (higher is better);
    ``score_batch(list of views, list of prompts) -> list[float]``.
    """

    def score(self, views: Any, prompt: str) -> float: ...

    def score_batch(self, views: list[Any], prompts: list[str]) -> list[float]: ...


def is_rigged(prior: Any) -> bool:
    """Whether ``prior`` has a skeleton that follows its shape: its topology is skinned (weights
    and joint names), it has ``joints(coeffs)``, and it does not say otherwise (``LinearPrior``'s
    ``is_rigged`` is False for a prior file without a joint basis)."""
    return (isinstance(prior, RiggedPrior) and prior.topology.is_rigged
            and getattr(prior, "is_rigged", True) is not False)


def is_humanoid(prior: Any) -> bool:
    """Whether ``prior`` is rigged and maps the humanoid bones onto its joints (a non-empty map)."""
    return (is_rigged(prior) and isinstance(prior, HumanoidPrior)
            and bool(getattr(prior, "humanoid_bones", None)))


def material_regions_of(prior: Any) -> MaterialRegions:
    """The prior's :class:`~morph.types.MaterialRegions` (``MaterialPrior``), else one region with morph's
    default (:meth:`MaterialRegions.uniform`: MPFB2's skin roughness, metalness 0) over every polygon."""
    from .errors import TopologyMismatchError

    count = int(prior.topology.polygon_sizes.numel())
    regions = prior.material_regions() if isinstance(prior, MaterialPrior) else None
    if regions is None:
        return MaterialRegions.uniform(count)
    if int(regions.polygon_region.numel()) != count:
        raise TopologyMismatchError(f"{type(prior).__name__}.material_regions() gives {regions.polygon_region.numel()} "
                                    f"polygon regions; the topology has {count} polygons (one region per polygon)")
    return regions
