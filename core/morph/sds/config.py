"""Configuration of the SDS objective (section ``sds``). Values: thesis §5.1 / MVDream defaults."""

from __future__ import annotations

from dataclasses import dataclass

from ..config.fields import StrEnum, setting

__all__ = ["SDSConfig", "DEFAULT_NEGATIVE_PROMPT", "DistillationObjective"]

DEFAULT_NEGATIVE_PROMPT = (
    "ugly, bad anatomy, blurry, pixelated obscure, unnatural colors, poor lighting, dull, and unclear, "
    "cropped, lowres, low quality, artifacts, duplicate, morbid, mutilated, poorly drawn face, deformed, "
    "dehydrated, bad proportions")


class DistillationObjective(StrEnum):
    """``sds.objective`` (member name = value: omegaconf writes an Enum field by name)."""

    auto = "auto"
    sds = "sds"
    x0 = "x0"


@dataclass
class SDSConfig:
    """Section ``sds``. ``view_dependent_prompting`` is text, not an Enum: YAML reads a bare
    ``true``/``false`` as a boolean, which ``morph.run.prompts.wants_view_prompts`` accepts."""

    # "sds": w(t) = 1 − ᾱ (DreamFusion); "x0": MVDream's x̂₀-reconstruction objective;
    # "auto": x0 for multi-view priors, sds otherwise.
    objective: DistillationObjective = DistillationObjective.auto
    # Thesis convention (Eq. 3.10): ε̂ = (1 + w)·ε_c − w·ε_u. diffusers' guidance_scale = w + 1.
    cfg_scale: float = setting(10.0, low=0, example="sds.cfg_scale=7.5")
    cfg_rescale: float = 0.5  # x0 objective only; 0 disables
    grad_clip: float = 0.0  # 0 = no clamp
    timestep_per_sample: bool = False  # False: one t per batch (MVDream)
    min_step_start: float = 0.98  # smallest timestep (fraction of 1000) at step 0
    max_step_start: float = 0.98  # largest timestep (fraction of 1000) at step 0
    min_step_end: float = 0.02  # smallest timestep once annealed (after anneal_steps)
    max_step_end: float = 0.50  # largest timestep once annealed
    anneal_steps: int = 8000  # steps over which the timestep range moves from *_start to *_end
    # sent as typed to the unconditional slot of CFG, for every view (MVDream's default string)
    negative_prompt: str = DEFAULT_NEGATIVE_PROMPT
    # append ", front view" / ", side view" / ", back view" / ", overhead view" by camera direction
    # (threestudio's prompt processor): "auto" = on for single-view priors (sd15, lora), off for
    # multi-view ones (mvdream); "true" / "false" force it
    view_dependent_prompting: str = "auto"
    # degrees (threestudio's defaults): |azimuth| < front_threshold from the prior's front is
    # "front", within back_threshold of its back is "back", elevation > overhead_threshold is "overhead"
    front_threshold: float = 45.0
    back_threshold: float = 45.0  # degrees within the prior's back that count as 'back view'
    overhead_threshold: float = 60.0  # elevation (degrees) above which a view is 'overhead view'
