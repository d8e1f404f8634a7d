"""Range checks of a resolved config: every entry point runs them before any model loads or folder exists.

The schema fixes each key's type; these fix the values a run cannot use (``-n 0`` would
write a "complete" run of no steps, ``camera.num_views=0`` used to fail only after the models
loaded, ``render --size 100000`` tried to allocate 320 GB). The ranges are declared on the
fields (:func:`morph.config.fields.setting`) of the core sections and of the selected plugins'
``Config``. Each message names the key, the value, the range and how to set it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from omegaconf import DictConfig, OmegaConf

from ..errors import ConfigError
from .fields import MAX_IMAGE_SIDE, value_range
from .schema import section_classes

__all__ = ["check_values", "MAX_IMAGE_SIDE"]


def check_values(config: DictConfig) -> DictConfig:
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
    _check_prompting(config)
    _check_view_groups(config)
    return config


def _check_view_groups(config: DictConfig) -> None:
    """camera.num_views must be whole groups of camera.views_per_group (``sample_cameras``' rule)."""
    views = OmegaConf.select(config, "camera.num_views", default=None)
    group = OmegaConf.select(config, "camera.views_per_group", default=None)
    if not isinstance(views, int) or not isinstance(group, int) or isinstance(group, bool):
        return
    if group < 1:
        raise ConfigError(f"camera.views_per_group must be >= 1; got {group}")
    group = min(views, group)
    if views % group:
        raise ConfigError(f"camera.num_views={views} is not a whole number of camera.views_per_group={group} "
                          f"view groups; use a multiple of {group}")


def _check_prompting(config: DictConfig) -> None:
    """run.prompt_template must keep {prompt}; sds.view_dependent_prompting is auto/true/false."""
    from ..run.prompts import templated_prompt, wants_view_prompts

    template = OmegaConf.select(config, "run.prompt_template", default="")
    if template:
        templated_prompt(str(template), "", key="run.prompt_template")
    switch = OmegaConf.select(config, "sds.view_dependent_prompting", default=None)
    if switch is not None:
        wants_view_prompts(switch, 1)
