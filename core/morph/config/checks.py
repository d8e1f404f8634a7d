"""Range checks of a resolved config: every entry point runs them before any model loads or folder exists.

The schema fixes each key's type; these fix the values a run cannot use (``-n 0`` would
write a "complete" run of no steps, ``camera.num_views=0`` used to fail only after the models
loaded, ``render --size 100000`` tried to allocate 320 GB). Each message names the key, the
value, the range and how to set it.
"""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig, OmegaConf

from ..errors import ConfigError

__all__ = ["check_values", "RANGES", "MAX_IMAGE_SIDE"]

#: largest side, in pixels, of one rendered view (turntable, preview, optimisation resolution)
MAX_IMAGE_SIDE = 2048

#: key -> (smallest, largest or None, how a user sets it)
RANGES: dict[str, tuple[float, float | None, str]] = {
    "optim.iterations": (1, None, "-n 500"),
    "camera.num_views": (1, 64, "camera.num_views=4"),
    "sds.cfg_scale": (0, None, "sds.cfg_scale=7.5"),
    "run.checkpoint_every": (0, None, "run.checkpoint_every=500 (0: only at the end)"),
    "run.preview_every": (0, None, "run.preview_every=250 (0: no previews)"),
    "run.turntable_resolution": (8, MAX_IMAGE_SIDE, "run.turntable_resolution=256"),
    "run.preview_resolution": (8, MAX_IMAGE_SIDE, "run.preview_resolution=128"),
    "run.texture_resolution": (8, 8192, "run.texture_resolution=1024"),
    "schedule.low_resolution": (8, MAX_IMAGE_SIDE, "schedule.low_resolution=64"),
    "schedule.high_resolution": (8, MAX_IMAGE_SIDE, "schedule.high_resolution=256"),
}


def _describe(low: float, high: float | None) -> str:
    return f"at least {low:g}" if high is None else f"from {low:g} to {high:g}"


def check_values(config: DictConfig) -> DictConfig:
    """Raise ``ConfigError`` for the first key of :data:`RANGES` outside its range; returns ``config``."""
    for key, (low, high, example) in RANGES.items():
        value: Any = OmegaConf.select(config, key, default=None)
        if value is None or isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        if value < low or (high is not None and value > high):
            raise ConfigError(f"{key}={value:g} is out of range: it must be {_describe(low, high)}; "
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
