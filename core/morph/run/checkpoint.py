"""Run checkpoints: everything needed to continue a run bit-identically, in one atomic file.

``<run>/checkpoint.pt`` holds the step to run next, the skip counters, the latent z, the albedo
and background field states, the optimiser state, every random state (``randomness.capture``)
and the resolved config the run started with. It is written with :func:`morph.atomic.write_torch`
so a crash (or a full disk: ``DiskFullError``) while saving leaves the previous checkpoint intact, and read with
``torch.load(weights_only=True)`` so a checkpoint cannot run code.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from ..atomic import write_torch
from ..errors import CheckpointError

__all__ = ["CHECKPOINT_NAME", "Checkpoint", "save_checkpoint", "load_checkpoint"]

CHECKPOINT_NAME = "checkpoint.pt"
_FORMAT = "morph-run-checkpoint"
_VERSION = 1
_KEYS = ("step", "skipped", "consecutive_skipped", "config_yaml", "state", "random")


@dataclass
class Checkpoint:
    """A run between two steps.

    Attributes:
        step: index of the next step to run (steps ``0 .. step-1`` are done).
        skipped: steps so far whose gradient was non-finite (never applied).
        consecutive_skipped: length of the current run of skipped steps.
        config_yaml: the resolved config the run was started with.
        state: ``RunState.state_dict()`` (z, fields, optimiser).
        random: ``randomness.capture(...)``.
    """

    step: int
    skipped: int
    consecutive_skipped: int
    config_yaml: str
    state: dict
    random: dict


def _tensor_bytes(value) -> int:
    if isinstance(value, torch.Tensor):
        return value.numel() * value.element_size()
    if isinstance(value, dict):
        return sum(_tensor_bytes(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return sum(_tensor_bytes(v) for v in value)
    return 0


def save_checkpoint(folder: str | Path, checkpoint: Checkpoint) -> Path:
    """Write ``<folder>/checkpoint.pt`` atomically; a full disk is a ``DiskFullError`` saying how much is needed.

    The previous checkpoint survives a failed write, so the run resumes from it once there is room.
    """
    path = Path(folder) / CHECKPOINT_NAME
    payload = {"format": _FORMAT, "version": _VERSION}
    payload.update({key: getattr(checkpoint, key) for key in _KEYS})
    # tensors plus the pickle and zip overhead
    return write_torch(path, payload, expected_bytes=_tensor_bytes(payload) + (1 << 16))


def load_checkpoint(folder: str | Path) -> Checkpoint:
    """Read ``<folder>/checkpoint.pt``; a missing, foreign or damaged file is a ``CheckpointError``."""
    path = Path(folder) / CHECKPOINT_NAME
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}; the run never reached its first checkpoint "
                              f"— start it again without --resume (with --overwrite)")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for damaged or foreign pickles
        raise CheckpointError(f"{path} is not a readable morph checkpoint ({exc}); "
                              f"start the run again with --overwrite") from exc
    if not isinstance(payload, dict) or payload.get("format") != _FORMAT:
        raise CheckpointError(f"{path} is not a morph run checkpoint; start the run again with --overwrite")
    if payload.get("version", 0) > _VERSION:
        raise CheckpointError(f"{path} has checkpoint version {payload.get('version')}; this morph reads "
                              f"up to {_VERSION} — upgrade morph to resume it")
    missing = [key for key in _KEYS if key not in payload]
    if missing:
        raise CheckpointError(f"{path} lacks {missing}; start the run again with --overwrite")
    return Checkpoint(**{key: payload[key] for key in _KEYS})
