"""A Live Link Face take for tests of face animation (``morph animate`` with a ``.csv`` capture).

:func:`write_capture` writes the CSV the Live Link Face app records (``Timecode``, ``BlendShapeCount``,
the 52 ARKit columns, the 9 head and eye rotation columns) with known values, so a test can
check what a face prior's animation shows frame by frame.
"""

from __future__ import annotations

import numpy as np

from ..animation.livelink import LIVELINK_BLENDSHAPE_COLUMNS, LIVELINK_ROTATION_COLUMNS

__all__ = ["FRAMES", "write_capture"]

FRAMES = 90  # 1.5 s at 60 fps: the timecode crosses a second, so the rate is read from the file


def write_capture(path, frames: int = FRAMES):
    """A Live Link Face take (all 52 + rotation columns): jawOpen ramps 0 -> 1, eyeBlinkLeft is 1 on
    frames 30..49, browInnerUp 0.5 throughout, the rest 0. Returns the [T, 52] values."""
    values = np.zeros((frames, 52))
    values[:, LIVELINK_BLENDSHAPE_COLUMNS.index("JawOpen")] = np.round(np.linspace(0, 1, frames), 4)
    values[30:50, LIVELINK_BLENDSHAPE_COLUMNS.index("EyeBlinkLeft")] = 1.0
    values[:, LIVELINK_BLENDSHAPE_COLUMNS.index("BrowInnerUp")] = 0.5
    header = ["Timecode", "BlendShapeCount", *LIVELINK_BLENDSHAPE_COLUMNS, *LIVELINK_ROTATION_COLUMNS]
    lines = [",".join(header)]
    for t in range(frames):
        position = 40 + t + 0.3 + 0.2 * np.sin(t)  # frames of a 60 fps timecode from 10:04:07:00, sub-frame jitter
        second, frame = divmod(position, 60)
        lines.append(f"10:04:{7 + int(second):02d}:{frame:06.3f},61,"
                     + ",".join(f"{v:g}" for v in values[t]) + "," + ",".join(["0.01"] * 9))
    path.write_text("\n".join(lines) + "\n")
    return values
