"""Configuration of ``morph run`` (sections ``optim``, ``schedule``, ``run``). Thesis §5.1 recipe."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["OptimConfig", "ScheduleConfig", "RunConfig", "RESUMABLE_KEYS"]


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
    deterministic: str = "auto"  # torch's deterministic kernels: "auto" (CPU only), "on", "off"
    output: str = ""  # default: runs/<prompt slug>
    checkpoint_every: int = 500
    keep_checkpoint: bool = False  # keep checkpoint.pt after the outputs are written (to extend the run later)
    preview_every: int = 250
    preview_resolution: int = 128  # side of each view in preview/ contact sheets
    texture_resolution: int = 1024
    turntable_resolution: int = 256  # side of each view in turntable.png
    # reconstruction objective: "l2" or "l1" on rgb; the mask (alpha) term is weighted by mask_weight
    reconstruction_loss: str = "l2"
    mask_weight: float = 1.0
    # give up (RunError) after this many consecutive steps with a non-finite gradient
    max_consecutive_skipped: int = 100


#: keys that may differ between a run and its ``--resume`` without changing its result
RESUMABLE_KEYS = ("optim.iterations", "run.checkpoint_every", "run.preview_every",
                  "run.preview_resolution", "run.output", "run.max_consecutive_skipped",
                  "run.texture_resolution", "run.turntable_resolution", "run.keep_checkpoint")
