"""Device names in configs -> ``torch.device``, one rule for the engine and every plugin."""

from __future__ import annotations

import torch

from .errors import ConfigError

__all__ = ["resolve_device"]


def resolve_device(name: str, key: str = "run.device") -> torch.device:
    """"" or "auto" is CUDA when available, else the CPU; ``key`` names the setting in errors."""
    if name in ("", "auto"):
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except (RuntimeError, ValueError) as exc:
        raise ConfigError(f"{key}={name!r} is not a device; use auto, cpu, cuda or cuda:N") from exc
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"{key}={name!r} but CUDA is not available here; use {key}=cpu (or auto)")
    if device.type not in ("cpu", "cuda"):
        raise ConfigError(f"{key}={name!r}: morph runs on cpu or cuda")
    return device
