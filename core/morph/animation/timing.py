"""A clip's frames: resampling to another frame rate, and picking a range of frames.

Resampling evaluates the clip at ``k / fps`` for every k up to its duration: rotations by
spherical linear interpolation between the two neighbouring source frames (on the short arc),
root translation and expression weights linearly — what a glTF client does between keys of a
``LINEAR`` sampler, so the resampled clip plays as the source does. Written here in numpy
because no installed library interpolates quaternion arrays (scipy is not a dependency); the
slerp is :func:`morph.animation.rotations.slerp`. The retargeter and the walk cycle resample through here too.
"""

from __future__ import annotations

import math
import re

import numpy as np

from ..errors import ConfigError
from .clip import Clip
from .rotations import slerp

__all__ = ["resample", "select_frames", "parse_frame_range"]

_RANGE = re.compile(r"^\s*(-?\d*)\s*:\s*(-?\d*)\s*$")


def resample(clip: Clip, fps: float) -> Clip:
    """``clip`` evaluated at ``fps`` frames per second over its duration (see module docstring)."""
    if not math.isfinite(fps) or fps <= 0:
        raise ConfigError(f"--fps {fps} must be a positive number of frames per second (e.g. --fps 30)")
    if abs(fps - clip.fps) < 1e-9 or clip.num_frames < 2:
        return Clip(fps=float(fps), joint_names=clip.joint_names, rotations=clip.rotations,
                    root_translation=clip.root_translation, expression_names=clip.expression_names,
                    expression_weights=clip.expression_weights, source=clip.source)
    count = int(math.floor(clip.duration * fps + 1e-6)) + 1  # a duration a rounding short of a frame keeps it
    position = np.arange(count) / fps * clip.fps  # in source frames
    low = np.minimum(np.floor(position).astype(np.int64), clip.num_frames - 2)
    t = position - low

    def linear(values: np.ndarray) -> np.ndarray:
        values = np.asarray(values, dtype=np.float64)
        shape = (-1,) + (1,) * (values.ndim - 1)
        return values[low] * (1 - t).reshape(shape) + values[low + 1] * t.reshape(shape)

    rotations, translation = clip.rotations, clip.root_translation
    if len(clip.joint_names):
        q = np.asarray(clip.rotations, dtype=np.float64)
        rotations = slerp(q[low], q[low + 1], np.repeat(t[:, None], q.shape[1], axis=1))
        translation = linear(clip.root_translation)
    weights = linear(clip.expression_weights) if len(clip.expression_names) else clip.expression_weights
    return Clip(fps=float(fps), joint_names=clip.joint_names, rotations=rotations, root_translation=translation,
                expression_names=clip.expression_names, expression_weights=weights, source=clip.source)


def parse_frame_range(text: str, count: int) -> tuple[int, int]:
    """``"A:B"`` -> (start, stop), Python-slice style (stop excluded; either side may be left out)."""
    match = _RANGE.match(text or "")
    if match is None:
        raise ConfigError(f"--frames {text!r} is not A:B (e.g. --frames 0:40, --frames 10:, --frames :25)")
    start = int(match.group(1)) if match.group(1) not in ("", "-") else 0
    stop = int(match.group(2)) if match.group(2) not in ("", "-") else count
    asked = start
    start, stop, _ = slice(start, stop).indices(count)
    if stop - start < 1 and asked >= count:
        # past the end: say how long the clip is, not how a range is written
        raise ConfigError(f"--frames {text!r} starts at frame {asked}, but the clip has {count} frames (0..{count - 1}); "
                          f"give a range within 0:{count} (e.g. --frames 0:{count}, or --frames "
                          f"{max(count // 2, 0)}: for its second half)")
    if stop - start < 1:
        raise ConfigError(f"--frames {text!r} selects no frame of a clip with {count} frames (0..{count - 1}); "
                          f"give A:B with A < B")
    return start, stop


def select_frames(clip: Clip, start: int, stop: int) -> Clip:
    """Frames ``start`` (included) to ``stop`` (excluded) of ``clip``; times restart at 0."""
    skeletal = bool(len(clip.joint_names))
    return Clip(fps=clip.fps, joint_names=clip.joint_names,
                rotations=np.asarray(clip.rotations)[start:stop] if skeletal else clip.rotations,
                root_translation=np.asarray(clip.root_translation)[start:stop] if skeletal else clip.root_translation,
                expression_names=clip.expression_names,
                expression_weights=(np.asarray(clip.expression_weights)[start:stop] if len(clip.expression_names)
                                    else clip.expression_weights),
                source=clip.source)
