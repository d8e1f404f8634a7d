"""Configuration of ``morph run`` (sections ``optim``, ``schedule``, ``run``). Thesis §5.1 recipe."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["OptimConfig", "ScheduleConfig", "RunConfig"]


@dataclass
class OptimConfig:
    iterations: int = 7000
    lr_coefficients: float = 0.01
    lr_encoding: float = 0.01
    lr_mlp: float = 0.001
    betas: list[float] = field(default_factory=lambda: [0.9, 0.99])
    eps: float = 1e-15
    weight_decay: float = 0.01
    clip_box: bool = True  # False: thesis ablation without the AABB


@dataclass
class ScheduleConfig:
    low_resolution: int = 64
    high_resolution: int = 256
    low_resolution_steps: int = 500


@dataclass
class RunConfig:
    prompt: str = ""
    objective: str = "sds"  # "sds" (diffusion prior) or "reconstruction" (fit given views)
    reference: str = ""  # reconstruction: folder of reference views + cameras.json
    seed: int = 0
    device: str = "auto"  # "auto" | "cpu" | "cuda" | "cuda:N"
    output: str = ""  # default: runs/<prompt slug>
    checkpoint_every: int = 500
    preview_every: int = 250
    texture_resolution: int = 1024
