"""The score-distillation objective the engine calls every step (owned by the core, not the priors).

``score_distillation(prior, rgb, embedding, cameras, step, config, generator)`` resizes the
renders to the prior's resolution (bilinear), VAE-encodes them with gradient, samples t from the
annealed schedule, adds noise drawn from ``generator``, asks the prior for both CFG branches and
returns a loss whose gradient w.r.t. the latents is ``grad / B``:

* ``"sds"`` (DreamFusion): grad = w(t)(ε̂_cfg − ε), w(t) = 1 − ᾱ, then ``nan_to_num`` and the
  optional clamp ``sds.grad_clip``; loss = ½‖x − sg(x − grad)‖² / B.
* ``"x0"`` (MVDream's reconstruction objective, thesis Eq. 4.15): loss = ½‖x − sg(x̂₀)‖² / B with
  x̂₀ from ε̂_cfg after CFG rescale; without rescale grad = (σ/α)(ε̂_cfg − ε), i.e. SDS with
  w(t) = σ/α = 1/√SNR.
* ``"auto"``: x0 for multi-view priors (``num_views > 1``), sds otherwise.

``grad_norm_uncond`` and ``grad_norm_cond`` are the norms of the thesis' two parts (Eq. 4.13) of
w(t)(ε̂_cfg − ε) with the objective's w(t), before rescale and clamp; ``grad_norm`` is the norm
of the gradient actually applied. Norms are L2 over the whole batch of latents, before the 1/B.
All of it is computed in float32 whatever the prior's dtype.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from ..errors import ConfigError, RunError
from ..types import Cameras, PromptEmbedding
from .config import DistillationObjective, SDSConfig
from .guidance import alpha_sigma, apply_cfg, decompose, epsilon_from_output, predict_x0, rescale_x0
from .schedule import sample_timesteps

__all__ = ["OBJECTIVES", "SDSResult", "resolve_objective", "score_distillation", "distillation_loss"]

OBJECTIVES = tuple(DistillationObjective)


@dataclass(frozen=True, eq=False)
class SDSResult:
    """One step of score distillation.

    Attributes:
        loss: scalar float32 tensor; d loss / d latents = grad / B.
        t: [B] int64 timesteps used.
        grad_norm: L2 norm of the applied gradient (all B latents, before the 1/B); a 0-dim
            float32 tensor on the latents' device, as are the two below (reading one as a
            Python float synchronises with the GPU).
        grad_norm_uncond, grad_norm_cond: norms of the unconditional part w(t)(ε_u − ε) and the
            conditional part (w_cfg + 1)·w(t)(ε_c − ε_u) (thesis Eq. 4.13).
        objective: "sds" or "x0".
    """

    loss: torch.Tensor
    t: torch.Tensor
    grad_norm: torch.Tensor
    grad_norm_uncond: torch.Tensor
    grad_norm_cond: torch.Tensor
    objective: str


def resolve_objective(config: SDSConfig, num_views: int) -> str:
    """``sds.objective`` -> "sds" or "x0" ("auto": x0 for multi-view priors)."""
    if config.objective not in OBJECTIVES:
        raise ConfigError(f"sds.objective={config.objective!r} is not one of {', '.join(OBJECTIVES)}")
    if config.objective == "auto":
        return "x0" if num_views > 1 else "sds"
    return str(config.objective)


def score_distillation(prior, rgb: torch.Tensor, embedding: PromptEmbedding, cameras: Cameras | None, step: int,
                       config: SDSConfig, generator: torch.Generator) -> SDSResult:
    """The SDS loss of renders ``rgb`` [B, 3, H, W] in [0, 1] at optimisation ``step``.

    ``generator`` draws t and the noise (on its own device, then moved to the latents'), so a
    seed fixes them. B must be a multiple of ``prior.num_views`` (views of one object contiguous).
    """
    if rgb.ndim != 4 or rgb.shape[1] != 3:
        raise RunError(f"score_distillation expects renders [B, 3, H, W]; got shape {tuple(rgb.shape)}")
    size = int(prior.resolution)
    if rgb.shape[-2:] != (size, size):
        rgb = F.interpolate(rgb, size=(size, size), mode="bilinear", align_corners=False)
    latents = prior.encode_images(rgb)
    t = sample_timesteps(step, config, int(prior.alphas_cumprod.shape[0]), latents.shape[0],
                         int(prior.num_views), generator).to(latents.device)
    noise = torch.randn(latents.shape, generator=generator, device=generator.device, dtype=torch.float32)
    return distillation_loss(prior, latents, embedding, cameras, t, noise.to(latents.device), config)


def distillation_loss(prior, latents: torch.Tensor, embedding: PromptEmbedding, cameras: Cameras | None,
                      t: torch.Tensor, noise: torch.Tensor, config: SDSConfig) -> SDSResult:
    """The loss for given latents [B, C, h, w] (with grad), timesteps t [B] and noise ε [B, C, h, w]."""
    objective = resolve_objective(config, int(prior.num_views))
    x = latents.float()
    alpha, sigma = alpha_sigma(prior.alphas_cumprod, t)
    with torch.no_grad():
        latents_t = alpha * x.detach() + sigma * noise.float()
        prediction = prior.predict_noise(latents_t, t, embedding, cameras)
        eps_uncond = epsilon_from_output(prediction.uncond, latents_t, alpha, sigma, prior.prediction_type)
        eps_cond = epsilon_from_output(prediction.cond, latents_t, alpha, sigma, prior.prediction_type)
        eps_cfg = apply_cfg(eps_uncond, eps_cond, config.cfg_scale)
        if objective == "sds":
            weight = 1.0 - alpha**2
            grad = weight * (eps_cfg - noise)
        else:
            weight = sigma / alpha
            x0 = predict_x0(latents_t, eps_cfg, alpha, sigma)
            if config.cfg_rescale > 0:
                x0_cond = predict_x0(latents_t, eps_cond, alpha, sigma)
                x0 = rescale_x0(x0, x0_cond, config.cfg_rescale, int(prior.num_views))
            grad = x.detach() - x0
        parts = decompose(eps_uncond, eps_cond, noise, config.cfg_scale, weight)
        grad = torch.nan_to_num(grad)
        if config.grad_clip > 0:
            grad = grad.clamp(-config.grad_clip, config.grad_clip)
        target = x.detach() - grad
    loss = 0.5 * F.mse_loss(x, target, reduction="sum") / x.shape[0]
    # the norms stay tensors: a float() here would wait for the GPU (the engine reads all at once)
    return SDSResult(loss=loss, t=t, grad_norm=grad.norm(), grad_norm_uncond=parts.uncond.norm(),
                     grad_norm_cond=parts.cond.norm(), objective=objective)
