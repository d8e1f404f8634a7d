"""Device and dtype selection, out-of-memory messages and quiet loading for the diffusion priors.

Every prior's Config has ``device`` ("" = cuda when available, else cpu), ``dtype`` ("auto" =
fp16 on CUDA, fp32 on CPU; or fp16 / bf16 / fp32: bf16 has fp32's range, so no overflow, at
fp16's speed on GPUs that have it, Ampere and later), ``memory_format`` ("auto" = channels-last
UNet and VAE on CUDA, where cuDNN's fp16/bf16 convolutions run NHWC natively; "channels_last" /
"contiguous") and ``compile`` (``torch.compile`` the UNet, mode ``compile_mode``).
"""

from __future__ import annotations

import contextlib
from typing import Iterator

import torch

from morph.config import StrEnum
from morph.devices import resolve_device as core_resolve_device
from morph.errors import ConfigError, RunError

__all__ = ["MemoryFormat", "resolve_device", "resolve_dtype", "resolve_memory_format", "out_of_memory_hint", "quiet_loading"]

_DTYPES = {"fp16": torch.float16, "float16": torch.float16, "half": torch.float16,
           "bf16": torch.bfloat16, "bfloat16": torch.bfloat16,
           "fp32": torch.float32, "float32": torch.float32, "float": torch.float32}

class MemoryFormat(StrEnum):
    """``diffusion.memory_format``: auto (channels-last on CUDA only), channels_last, contiguous.

    Member name = value: omegaconf reads and writes an Enum field by member name (config.yaml keeps
    ``memory_format: auto``). ``dtype`` stays text: it is ``str`` in every diffusion plugin's contract.
    """

    auto = "auto"
    channels_last = "channels_last"
    contiguous = "contiguous"


def resolve_device(value: str) -> torch.device:
    """``diffusion.device`` -> torch.device; "" or "auto" picks CUDA when it is available."""
    return core_resolve_device(value, key="diffusion.device")


def resolve_dtype(value: str, device: torch.device) -> torch.dtype:
    """``diffusion.dtype`` -> torch.dtype; "auto" is fp16 on CUDA and fp32 on CPU."""
    if value == "auto":
        return torch.float16 if device.type == "cuda" else torch.float32
    if value not in _DTYPES:
        raise ConfigError(f"diffusion.dtype={value!r} is not one of auto, fp16, bf16, fp32")
    dtype = _DTYPES[value]
    if dtype == torch.bfloat16 and device.type == "cuda" and not torch.cuda.is_bf16_supported():
        raise ConfigError(f"diffusion.dtype={value}: {torch.cuda.get_device_name(device)} has no bf16; "
                          f"use diffusion.dtype=fp16 (or auto)")
    return dtype


_MEMORY_FORMATS = {"channels_last": torch.channels_last, "contiguous": torch.contiguous_format}


def resolve_memory_format(value: str, device: torch.device) -> torch.memory_format:
    """``diffusion.memory_format`` -> the UNet's and VAE's; "auto" is channels-last on CUDA only.

    On the CPU, oneDNN converts NHWC back and forth around its own layouts, so it gains nothing there.
    """
    if value == "auto":
        return torch.channels_last if device.type == "cuda" else torch.contiguous_format
    if value not in _MEMORY_FORMATS:
        raise ConfigError(f"diffusion.memory_format={value!r} is not one of auto, channels_last, contiguous")
    return _MEMORY_FORMATS[value]


COMPILE_MODES = ("default", "reduce-overhead", "max-autotune", "max-autotune-no-cudagraphs")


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
