"""Noise parameterisations, classifier-free guidance and its decomposition (all in float32).

Notation: ᾱ = alphas_cumprod[t], α = √ᾱ, σ = √(1 − ᾱ), x_t = α·x + σ·ε.

* ε from a model output: epsilon models ε̂ = out; v-prediction ε̂ = σ·x_t + α·v
  (inverse: v = α·ε − σ·x₀). x̂₀ = (x_t − σ·ε̂) / α.
* CFG in the thesis convention (Eq. 3.10): ε̂_cfg = (1 + w)·ε_c − w·ε_u = ε_u + (w + 1)(ε_c − ε_u).
  diffusers and MVDream write ε_u + s(ε_c − ε_u): s = w + 1, so MVDream's s = 50 is w = 49
  (:func:`cfg_scale_from_guidance_scale`). ``SDSConfig.cfg_scale`` is w.
* Decomposition (thesis Eq. 4.13, exact): w(t)(ε̂_cfg − ε) = w(t)(ε_u − ε) + (w + 1)·w(t)(ε_c − ε_u);
  the first part pulls towards realistic images, the second towards the prompt (and, when it
  dominates, over-saturates).
* CFG rescale (MVDream, factor r, per object over its views):
  x̂₀ ← r·x̂₀·std(x̂₀_cond)/std(x̂₀) + (1 − r)·x̂₀.

Tensors are latents [B, C, h, w]; ``alpha``/``sigma`` broadcast as [B, 1, 1, 1].
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ..errors import ConfigError

__all__ = [
    "PREDICTION_TYPES",
    "alpha_sigma",
    "epsilon_from_output",
    "v_from_epsilon",
    "predict_x0",
    "apply_cfg",
    "cfg_scale_from_guidance_scale",
    "GradientParts",
    "decompose",
    "rescale_x0",
]

PREDICTION_TYPES = ("epsilon", "v_prediction")


def alpha_sigma(alphas_cumprod: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """α = √ᾱ_t and σ = √(1 − ᾱ_t), each [B, 1, 1, 1] float32 on the device of ``t``."""
    alpha_bar = alphas_cumprod.to(device=t.device, dtype=torch.float32)[t].reshape(-1, 1, 1, 1)
    return alpha_bar.sqrt(), (1.0 - alpha_bar).sqrt()


def epsilon_from_output(output: torch.Tensor, latents_t: torch.Tensor, alpha: torch.Tensor, sigma: torch.Tensor,
                        prediction_type: str) -> torch.Tensor:
    """The model's noise estimate ε̂ from its raw output (float32)."""
    output = output.float()
    if prediction_type == "epsilon":
        return output
    if prediction_type == "v_prediction":
        return sigma * latents_t.float() + alpha * output
    raise ConfigError(f"unknown prediction_type {prediction_type!r}; a diffusion prior predicts one of "
                      f"{', '.join(PREDICTION_TYPES)}")


def v_from_epsilon(epsilon: torch.Tensor, latents_t: torch.Tensor, alpha: torch.Tensor,
                   sigma: torch.Tensor) -> torch.Tensor:
    """v = α·ε − σ·x₀ for the x₀ implied by ε and x_t (the inverse of :func:`epsilon_from_output`)."""
    return alpha * epsilon - sigma * predict_x0(latents_t, epsilon, alpha, sigma)


def predict_x0(latents_t: torch.Tensor, epsilon: torch.Tensor, alpha: torch.Tensor,
               sigma: torch.Tensor) -> torch.Tensor:
    """x̂₀ = (x_t − σ·ε̂) / α."""
    return (latents_t.float() - sigma * epsilon) / alpha


def apply_cfg(eps_uncond: torch.Tensor, eps_cond: torch.Tensor, cfg_scale: float) -> torch.Tensor:
    """ε̂_cfg = ε_u + (w + 1)(ε_c − ε_u), w = ``cfg_scale`` (thesis Eq. 3.10)."""
    return eps_uncond + (cfg_scale + 1.0) * (eps_cond - eps_uncond)


def cfg_scale_from_guidance_scale(guidance_scale: float) -> float:
    """diffusers/MVDream ``guidance_scale`` s -> the thesis' w = s − 1."""
    return guidance_scale - 1.0


@dataclass(frozen=True, eq=False)
class GradientParts:
    """The two parts of an SDS gradient, [B, C, h, w] each; ``uncond + cond`` is the whole."""

    uncond: torch.Tensor
    cond: torch.Tensor

    @property
    def total(self) -> torch.Tensor:
        return self.uncond + self.cond


def decompose(eps_uncond: torch.Tensor, eps_cond: torch.Tensor, noise: torch.Tensor, cfg_scale: float,
              weight: torch.Tensor) -> GradientParts:
    """w(t)(ε_u − ε) and (w_cfg + 1)·w(t)(ε_c − ε_u) (thesis Eq. 4.13), ``weight`` = w(t) [B, 1, 1, 1]."""
    return GradientParts(uncond=weight * (eps_uncond - noise),
                         cond=(cfg_scale + 1.0) * weight * (eps_cond - eps_uncond))


def rescale_x0(x0_cfg: torch.Tensor, x0_cond: torch.Tensor, factor: float, group_size: int) -> torch.Tensor:
    """MVDream's CFG rescale: match the std of x̂₀_cfg to x̂₀_cond per object of ``group_size`` views."""
    if factor == 0.0:
        return x0_cfg
    shape = (-1, group_size) + tuple(x0_cfg.shape[1:])
    std_cfg = x0_cfg.reshape(shape).std(dim=(1, 2, 3, 4), keepdim=True) + 1e-8
    std_cond = x0_cond.reshape(shape).std(dim=(1, 2, 3, 4), keepdim=True) + 1e-8
    adjusted = (x0_cfg.reshape(shape) * (std_cond / std_cfg)).reshape(x0_cfg.shape)
    return factor * adjusted + (1.0 - factor) * x0_cfg
