"""Score distillation: the objective, weighting, CFG and timestep schedule (owned by the core).

The engine calls :func:`score_distillation` once per step; diffusion priors only encode and
predict noise (``morph.protocols.DiffusionPrior``). Formulas: ``guidance`` (CFG, v-prediction,
decomposition, rescale), ``schedule`` (MVDream's timestep annealing), ``distillation`` (the losses).
Only the config is imported eagerly, so reading the config schema does not import torch.
"""

from __future__ import annotations

import importlib

from .config import DEFAULT_NEGATIVE_PROMPT, SDSConfig

_LAZY = {
    "SDSResult": "distillation", "score_distillation": "distillation", "distillation_loss": "distillation",
    "resolve_objective": "distillation", "timestep_range": "schedule", "timestep_bounds": "schedule",
    "sample_timesteps": "schedule", "apply_cfg": "guidance", "cfg_scale_from_guidance_scale": "guidance",
    "decompose": "guidance", "epsilon_from_output": "guidance", "v_from_epsilon": "guidance",
}

__all__ = ["SDSConfig", "DEFAULT_NEGATIVE_PROMPT", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
