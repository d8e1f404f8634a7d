"""Timestep annealing and sampling for score distillation (MVDream's schedule, kept by the thesis).

The sampling range is a pair of fractions of the T training steps that move linearly from
(``min_step_start``, ``max_step_start``) at step 0 to (``min_step_end``, ``max_step_end``) at
``anneal_steps`` and stay there: by default t = 980 at the start and t ~ U[20, 500] from step
8000 on. As in MVDream, the integer bounds are ⌊fraction·T⌋ and t is uniform over them
inclusive. One t serves the whole batch (MVDream), or one per object (``timestep_per_sample``):
the views of one object always share their t, since a multi-view model denoises them jointly.
"""

from __future__ import annotations

import math

import torch

from ..errors import ConfigError
from .config import SDSConfig

__all__ = ["timestep_range", "timestep_bounds", "sample_timesteps"]


def timestep_range(step: int, config: SDSConfig) -> tuple[float, float]:
    """(min_t_fraction, max_t_fraction) at optimisation ``step``, linearly annealed and clamped."""
    progress = 1.0 if config.anneal_steps <= 0 else min(max(step / config.anneal_steps, 0.0), 1.0)
    low = config.min_step_start + (config.min_step_end - config.min_step_start) * progress
    high = config.max_step_start + (config.max_step_end - config.max_step_start) * progress
    if not 0.0 <= low <= high <= 1.0:
        raise ConfigError(f"sds timestep fractions must satisfy 0 <= min <= max <= 1; at step {step} they are "
                          f"min {low:.3f}, max {high:.3f} (check sds.min_step_* and sds.max_step_*)")
    return low, high


def timestep_bounds(step: int, config: SDSConfig, num_train_timesteps: int) -> tuple[int, int]:
    """Inclusive integer bounds [t_min, t_max] of the sampled timesteps, within [0, T − 1]."""
    low, high = timestep_range(step, config)
    # The epsilon keeps 0.98 · 1000 at 980 despite binary rounding.
    t_max = min(math.floor(high * num_train_timesteps + 1e-6), num_train_timesteps - 1)
    t_min = min(math.floor(low * num_train_timesteps + 1e-6), t_max)
    return t_min, t_max


def sample_timesteps(step: int, config: SDSConfig, num_train_timesteps: int, batch_size: int,
                     group_size: int, generator: torch.Generator) -> torch.Tensor:
    """[batch_size] int64 timesteps on ``generator.device``; views of one object (``group_size``) share t.

    Args:
        group_size: views per object (the prior's ``num_views``); ``batch_size`` is a multiple of it.
    """
    if batch_size % group_size:
        raise ConfigError(f"a batch of {batch_size} views is not a whole number of {group_size}-view objects; "
                          f"set camera.num_views to a multiple of {group_size}")
    t_min, t_max = timestep_bounds(step, config, num_train_timesteps)
    draws = 1 if not config.timestep_per_sample else batch_size // group_size
    t = torch.randint(t_min, t_max + 1, (draws,), generator=generator, device=generator.device)
    return t.repeat_interleave(batch_size // draws)
