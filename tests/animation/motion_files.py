"""A Live Link Face CSV for the ``morph animate`` tests (the layout ``morph.animation.livelink`` reads)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

__all__ = ["write_livelink_csv"]


def write_livelink_csv(path: Path, weights: dict[str, np.ndarray], fps: int = 30) -> Path:
    """Live Link Face layout: Timecode, BlendShapeCount, then one capitalised ARKit column per shape."""
    names = list(weights)
    frames = len(next(iter(weights.values())))
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(["Timecode", "BlendShapeCount", *[n[0].upper() + n[1:] for n in names]])
        for t in range(frames):
            timecode = f"00:00:{t // fps:02d}:{t % fps:02d}.000"
            writer.writerow([timecode, len(names), *[f"{weights[n][t]:.6f}" for n in names]])
    return path
