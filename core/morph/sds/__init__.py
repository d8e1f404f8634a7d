"""Score distillation: the objective, weighting, CFG and timestep schedule (owned by the core).

The engine calls :func:`score_distillation` once per step; diffusion priors only encode and
predict noise (``morph.protocols.DiffusionPrior``). Formulas: ``guidance`` (CFG, v-prediction,
decomposition, rescale), ``schedule`` (MVDream's timestep annealing), ``distillation`` (the losses).
Only the config is imported eagerly, so reading the config schema does not import torch.
"""

from __future__ import annotations

from ..lazy import attach
from .config import DEFAULT_NEGATIVE_PROMPT, SDSConfig

_EXPORTS = {
    **{name: "morph.sds.distillation" for name in (
        "SDSResult", "score_distillation", "distillation_loss", "resolve_objective")},
    **{name: "morph.sds.schedule" for name in ("timestep_range", "timestep_bounds", "sample_timesteps")},
    **{name: "morph.sds.guidance" for name in (
        "apply_cfg", "cfg_scale_from_guidance_scale", "decompose", "epsilon_from_output", "v_from_epsilon")},
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS, eager=("SDSConfig", "DEFAULT_NEGATIVE_PROMPT"))
