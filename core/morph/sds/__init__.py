"""Score distillation: the objective, weighting, CFG and timestep schedule (owned by the core)."""

from .config import DEFAULT_NEGATIVE_PROMPT, SDSConfig

__all__ = ["SDSConfig", "DEFAULT_NEGATIVE_PROMPT"]
