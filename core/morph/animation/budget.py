"""How many frames ``morph animate`` takes on, checked before the frames are read, made or written.

Every frame of a clip is posed, kept in memory and written three times (``clip.npz``,
``mesh.glb``, ``mesh.usdc``), so the frame count is what bounds the memory and the disk an
animation needs. Measured on the body asset: a 100,000-frame BVH took 5.5 GB of memory and
wrote 660 MB. Two bounds follow, both checked before any work:

* :data:`MAX_FPS` — ``--fps`` above it is refused: the fastest optical motion-capture systems
  record at about 1,000 frames per second, and a higher rate only multiplies the frames of the
  same motion (``--fps 1e8`` on a 1-second clip asked for 93 GiB);
* :data:`MAX_FRAMES` — a clip of more frames (after ``--fps``) is refused unless ``--max-frames``
  allows it: 20,000 frames is 11 minutes at 30 fps, about 1.1 GB of memory and 130 MB of files
  on the body asset; the message gives the size and both ways on (``--frames``, ``--max-frames``).

Before writing, :func:`written_bytes` estimates what the three files take, and the command says so.
"""

from __future__ import annotations

import math

from ..errors import ConfigError

__all__ = ["MAX_FPS", "MAX_FRAMES", "check_fps", "check_frame_count", "frames_at", "written_bytes", "megabytes", "LARGE_WRITE"]

MAX_FPS = 1000.0
MAX_FRAMES = 20_000
#: bytes of animation data above which ``morph animate`` says, before writing, how much it will write
LARGE_WRITE = 100_000_000
#: bytes one frame adds per joint: float64 quaternion (clip.npz) + float32 quaternion (GLB) + USD's
#: quatf rotation, float3 translation and half3 scale
_BYTES_PER_JOINT = 4 * 8 + 4 * 4 + 16 + 12 + 6
#: bytes one frame adds per expression weight: float64 (clip.npz), float32 (GLB), float (USD)
_BYTES_PER_EXPRESSION = 8 + 4 + 4
#: the root translation (float64 + float32) and the time keys of GLB and USD
_BYTES_PER_FRAME = 3 * (8 + 4) + 4 + 8


def check_fps(fps: float | None) -> None:
    """``ConfigError`` for an ``--fps`` that is not a positive number up to :data:`MAX_FPS`."""
    if fps is None:
        return
    if not (math.isfinite(float(fps)) and float(fps) > 0):
        raise ConfigError(f"--fps {fps:g} must be a positive number of frames per second (e.g. --fps 30)")
    if float(fps) > MAX_FPS:
        raise ConfigError(f"--fps {fps:g} is above {MAX_FPS:g}, the rate of the fastest motion-capture systems; a "
                          f"higher rate only multiplies the frames of the same motion: pass --fps {MAX_FPS:g} or less")


def frames_at(source_frames: int, source_fps: float, fps: float | None) -> int:
    """Frames of a clip of ``source_frames`` at ``source_fps`` once resampled to ``fps`` (None: unchanged)."""
    if fps is None or source_frames < 2 or abs(float(fps) - source_fps) < 1e-9:
        return int(source_frames)
    duration = (source_frames - 1) / source_fps
    return int(math.floor(duration * float(fps) + 1e-6)) + 1  # as morph.animation.timing.resample counts


def check_frame_count(frames: int, fps: float, max_frames: int, what: str) -> None:
    """``ConfigError`` when ``frames`` (at ``fps``) exceed ``max_frames``; ``what``: the motion file."""
    if frames <= max_frames:
        return
    minutes = frames / fps / 60 if fps > 0 else float("nan")
    raise ConfigError(f"{what} has {frames:,} frames at {fps:g} fps ({minutes:.1f} min), more than --max-frames "
                      f"{max_frames:,}; a clip this long needs memory and disk in proportion (a 100,000-frame body "
                      f"clip takes about 5.5 GB of memory and writes about 660 MB): keep a part with --frames A:B, "
                      f"lower --fps, or pass --max-frames {frames} to animate all of it")


def written_bytes(frames: int, joints: int, expressions: int) -> int:
    """About how many bytes ``clip.npz``, ``mesh.glb`` and ``mesh.usdc`` add for a clip of this size."""
    return frames * (joints * _BYTES_PER_JOINT + expressions * _BYTES_PER_EXPRESSION + _BYTES_PER_FRAME)


def megabytes(count: int) -> str:
    return f"{count / 1e6:,.1f} MB" if count >= 1e5 else f"{count / 1e3:,.0f} kB"
