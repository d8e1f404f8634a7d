"""Device and dtype selection, out-of-memory messages and quiet loading for the diffusion priors.

Every prior's Config has ``device`` ("" = cuda when available, else cpu) and ``dtype``
("auto" = fp16 on CUDA, fp32 on CPU; or fp16 / bf16 / fp32).
"""

from __future__ import annotations

import contextlib
from typing import Iterator

import torch

from morph.devices import resolve_device as core_resolve_device
from morph.errors import ConfigError, RunError

__all__ = ["resolve_device", "resolve_dtype", "out_of_memory_hint", "quiet_loading"]

_DTYPES = {"fp16": torch.float16, "float16": torch.float16, "half": torch.float16,
           "bf16": torch.bfloat16, "bfloat16": torch.bfloat16,
           "fp32": torch.float32, "float32": torch.float32, "float": torch.float32}


def resolve_device(value: str) -> torch.device:
    """``diffusion.device`` -> torch.device; "" or "auto" picks CUDA when it is available."""
    return core_resolve_device(value, key="diffusion.device")


def resolve_dtype(value: str, device: torch.device) -> torch.dtype:
    """``diffusion.dtype`` -> torch.dtype; "auto" is fp16 on CUDA and fp32 on CPU."""
    if value == "auto":
        return torch.float16 if device.type == "cuda" else torch.float32
    if value not in _DTYPES:
        raise ConfigError(f"diffusion.dtype={value!r} is not one of auto, fp16, bf16, fp32")
    return _DTYPES[value]


@contextlib.contextmanager
def out_of_memory_hint(what: str, hint: str) -> Iterator[None]:
    """Turn a CUDA out-of-memory error into a ``RunError`` that names the settings that help."""
    try:
        yield
    except torch.OutOfMemoryError as exc:
        raise RunError(f"CUDA out of memory while {what}. To lower memory: {hint}") from exc


@contextlib.contextmanager
def quiet_loading() -> Iterator[None]:
    """Hide diffusers/transformers progress bars and info logs while a prior loads."""
    from diffusers.utils import logging as diffusers_logging
    from transformers.utils import logging as transformers_logging

    bars = diffusers_logging.is_progress_bar_enabled()
    levels = diffusers_logging.get_verbosity(), transformers_logging.get_verbosity()
    diffusers_logging.disable_progress_bar()
    transformers_logging.disable_progress_bar()
    diffusers_logging.set_verbosity_error()
    transformers_logging.set_verbosity_error()
    try:
        yield
    finally:
        diffusers_logging.set_verbosity(levels[0])
        transformers_logging.set_verbosity(levels[1])
        if bars:
            diffusers_logging.enable_progress_bar()
            transformers_logging.enable_progress_bar()
