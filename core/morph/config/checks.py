"""Range checks of a resolved config, read from the fields' metadata.

The schema fixes each key's type; the ranges fix the values a run cannot use (``-n 0`` would
write a "complete" run of no steps, ``camera.num_views=0`` used to fail only after the models
loaded, ``render --size 100000`` tried to allocate 320 GB). They are declared on the fields
(:func:`morph.config.fields.setting`) of the core sections and of the selected plugins'
``Config``, and walked here over every section a resolved config has. Each message names the
key, the value, the range and how to set it. The rules that tie sections together (a prompt
template, view groups) are the run's: :func:`morph.run.resolve.check_values` runs them after
these.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from omegaconf import DictConfig, OmegaConf

from ..errors import ConfigError
from .fields import MAX_IMAGE_SIDE, value_range
from .sections import section_classes

__all__ = ["check_ranges", "MAX_IMAGE_SIDE"]


def check_ranges(config: DictConfig) -> DictConfig:
    """Raise ``ConfigError`` for the first field outside its declared range; returns ``config``."""
    for section, cls in section_classes(config).items():
        for field in dataclasses.fields(cls):
            bounds = value_range(field)
            if bounds is None:
                continue
            key = f"{section}.{field.name}"
            value: Any = OmegaConf.select(config, key, default=None)
            if value is None or isinstance(value, bool) or not isinstance(value, (int, float)):
                continue
            if not bounds.contains(value):
                example = bounds.example or f"{key}={field.default}"
                raise ConfigError(f"{key}={value:g} is out of range: it must be {bounds.words()}; "
                                  f"set it with e.g. {example}")
    return config
