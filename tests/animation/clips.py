"""Clips built directly in Python for the animation tests: known rotations, travel and expression weights."""

from __future__ import annotations

import numpy as np

from morph.animation import AnimationTarget, Clip

__all__ = ["axis_angle_quaternions", "swing_clip", "expression_clip"]


def axis_angle_quaternions(axis, angles) -> np.ndarray:
    """[T, 4] quaternions (x, y, z, w) turning by ``angles`` [T] radians about the unit ``axis`` (morph frame)."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    angles = np.asarray(angles, dtype=np.float64)
    return np.concatenate([np.sin(angles / 2)[:, None] * axis[None], np.cos(angles / 2)[:, None]], axis=1)


def swing_clip(target: AnimationTarget, frames: int = 9, fps: float = 24.0, travel: float = 0.3,
               expressions: dict[str, tuple[float, float]] | None = None, seed: int = 0) -> Clip:
    """Every non-root joint swings about its own seeded axis (up to ±35°), the roots travel ``travel``
    metres towards the front (−y) and rise a little; ``expressions``: name -> (first, last) weight, ramped."""
    rng = np.random.default_rng(seed)
    count = len(target.joint_names)
    phase = np.linspace(0.0, 1.0, frames)
    rotations = np.zeros((frames, count, 4))
    rotations[..., 3] = 1.0
    for j, parent in enumerate(target.joint_parents):
        axis = rng.normal(size=3)
        amplitude = np.radians(rng.uniform(10, 35)) * (0.3 if parent == -1 else 1.0)
        rotations[:, j] = axis_angle_quaternions(axis, amplitude * np.sin(2 * np.pi * phase + rng.uniform(0, 1)))
    root = np.stack([np.zeros(frames), -travel * phase, 0.02 * np.sin(2 * np.pi * phase)], axis=1)
    names, weights = (), np.zeros((0, 0))
    if expressions:
        names = tuple(expressions)
        weights = np.stack([np.linspace(a, b, frames) for a, b in expressions.values()], axis=1)
    return Clip(fps=fps, joint_names=tuple(target.joint_names), rotations=rotations, root_translation=root,
                expression_names=names, expression_weights=weights, source="test swing")


def expression_clip(names, frames: int = 7, fps: float = 30.0) -> Clip:
    """Expression weights only (a face capture): target e ramps 0 -> 1 -> 0, shifted by e frames."""
    phase = np.linspace(0.0, 1.0, frames)
    weights = np.stack([np.clip(np.sin(np.pi * (phase + 0.1 * e)), 0, 1) for e in range(len(names))], axis=1)
    return Clip(fps=fps, expression_names=tuple(names), expression_weights=weights, source="test face capture")
