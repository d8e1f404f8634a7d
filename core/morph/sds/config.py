"""Configuration of the SDS objective (section ``sds``). Values: thesis §5.1 / MVDream defaults."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["SDSConfig", "DEFAULT_NEGATIVE_PROMPT"]

DEFAULT_NEGATIVE_PROMPT = (
    "ugly, bad anatomy, blurry, pixelated obscure, unnatural colors, poor lighting, dull, and unclear, "
    "cropped, lowres, low quality, artifacts, duplicate, morbid, mutilated, poorly drawn face, deformed, "
    "dehydrated, bad proportions")


@dataclass
class SDSConfig:
    # "sds": w(t) = 1 − ᾱ (DreamFusion); "x0": MVDream's x̂₀-reconstruction objective;
    # "auto": x0 for multi-view priors, sds otherwise.
    objective: str = "auto"
    # Thesis convention (Eq. 3.10): ε̂ = (1 + w)·ε_c − w·ε_u. diffusers' guidance_scale = w + 1.
    cfg_scale: float = 10.0
    cfg_rescale: float = 0.5  # x0 objective only; 0 disables
    grad_clip: float = 0.0  # 0 = no clamp
    timestep_per_sample: bool = False  # False: one t per batch (MVDream)
    min_step_start: float = 0.98
    max_step_start: float = 0.98
    min_step_end: float = 0.02
    max_step_end: float = 0.50
    anneal_steps: int = 8000
    negative_prompt: str = DEFAULT_NEGATIVE_PROMPT
