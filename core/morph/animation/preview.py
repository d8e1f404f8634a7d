"""Pictures of a clip on an asset: a contact sheet of frames and an animated GIF.

Both draw the posed mesh (:func:`~.asset.posed_vertices`) with morph's own renderer path
(:func:`morph.render.pipeline.render_views`) and the run's baked textures, from the front
(azimuth 0) and the side (azimuth 90, the asset's left), as the turntable does (fov 30°,
elevation 10°, light at the camera). The cameras are anchored to the world box that holds
every frame of the motion, not to each frame's own box, so the body is drawn at one scale and
the hips are seen to travel.

The preview is a GIF written by Pillow's GIF encoder (adaptive 256-colour palette per frame,
looping): Pillow is already a dependency, and no MP4 encoder is installed with morph
(imageio-ffmpeg/PyAV would be a heavy addition for a preview). GIF frame durations are whole
centiseconds, so the preview plays at most :data:`MAX_PREVIEW_FPS` frames per second, taking
the clip's frames nearest to those times.
"""

from __future__ import annotations

import io
from typing import Any, Sequence

import numpy as np
import torch
from PIL import Image, ImageDraw

from ..prior import ProgressCallback, no_progress
from ..render.cameras import ndc_focal, orbit_cameras
from ..render.pipeline import render_views

__all__ = ["preview_frames", "sheet_frames", "motion_box", "render_frames", "contact_sheet", "gif_bytes", "MAX_PREVIEW_FPS",
           "MAX_PREVIEW_FRAMES", "VIEW_AZIMUTHS", "LABEL_HEIGHT"]

#: front and side (the asset's left) views
VIEW_AZIMUTHS = (0.0, 90.0)
MAX_PREVIEW_FPS = 25.0  # GIF delays are centiseconds; 25 fps = 4 cs exactly
MAX_PREVIEW_FRAMES = 250  # 10 s at 25 fps: longer clips play sped up in the preview, not in the files
LABEL_HEIGHT = 14  # pixels of the band above the contact sheet's frames
_FOV_DEG, _ELEVATION_DEG, _MARGIN = 30.0, 10.0, 1.15


def sheet_frames(count: int, columns: int) -> list[int]:
    """``columns`` evenly spaced frame indices of a clip of ``count`` frames, first and last included."""
    columns = max(1, min(int(columns), count))
    return sorted(set(int(round(x)) for x in np.linspace(0, count - 1, columns)))


def preview_frames(count: int, fps: float) -> tuple[list[int], float]:
    """(frame indices, playback fps) of the GIF preview of a clip of ``count`` frames at ``fps``."""
    rate = min(float(fps), MAX_PREVIEW_FPS)
    times = np.arange(0.0, (count - 1) / fps + 1e-9, 1.0 / rate)
    frames = np.unique(np.minimum(np.round(times * fps).astype(np.int64), count - 1))
    if len(frames) > MAX_PREVIEW_FRAMES:
        frames = frames[np.round(np.linspace(0, len(frames) - 1, MAX_PREVIEW_FRAMES)).astype(np.int64)]
        rate = rate * len(times) / MAX_PREVIEW_FRAMES
    return frames.tolist(), rate


def motion_box(posed: np.ndarray, box: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(low [3], high [3]) of posed frames [F, N, 3], grown from ``box`` when given (chunk by chunk)."""
    points = np.asarray(posed, dtype=np.float64).reshape(-1, 3)
    low, high = points.min(axis=0), points.max(axis=0)
    return (low, high) if box is None else (np.minimum(box[0], low), np.maximum(box[1], high))


def render_frames(posed: np.ndarray, topology: Any, renderer: Any, albedo: Any = None, size: int = 256,
                  box: tuple[np.ndarray, np.ndarray] | None = None, progress: ProgressCallback = no_progress,
                  stage: str = "rendering frames", done: int = 0, total: int | None = None) -> np.ndarray:
    """uint8 [F, V, size, size, 3]: each posed frame [F, N, 3] (world) from the views of :data:`VIEW_AZIMUTHS`.

    ``box``: the world box the cameras frame (default: these frames' :func:`motion_box`); pass the
    whole motion's when rendering it in chunks. ``done``/``total`` place the chunk in the progress.
    """
    low, high = (torch.as_tensor(b, dtype=torch.float32) for b in (box or motion_box(posed)))
    frame = ((low + high) / 2, (high - low).max())  # the motion's box: one scale for every frame
    distance = 0.5 * float(ndc_focal(torch.tensor(_FOV_DEG))) * _MARGIN
    cameras = orbit_cameras(list(VIEW_AZIMUTHS), _ELEVATION_DEG, _FOV_DEG, distance)
    posed = torch.as_tensor(np.asarray(posed), dtype=torch.float32)
    total = len(posed) if total is None else total
    images = np.empty((len(posed), len(VIEW_AZIMUTHS), size, size, 3), dtype=np.uint8)
    progress(stage, done, total)
    with torch.no_grad():
        for f, verts in enumerate(posed):
            rgb = render_views(verts, topology, cameras, renderer, (size, size), albedo=albedo, background=1.0,
                               frame=frame).rgb
            images[f] = (rgb.clamp(0, 1).permute(0, 2, 3, 1).cpu().numpy() * 255).round().astype(np.uint8)
            progress(stage, done + f + 1, total)
    return images


def contact_sheet(images: np.ndarray, frames: Sequence[int], fps: float) -> Image.Image:
    """Columns = frames, rows = views, under a :data:`LABEL_HEIGHT` band naming each frame and its time."""
    count, views, size = images.shape[:3]
    grid = images.transpose(1, 2, 0, 3, 4).reshape(views * size, count * size, 3)
    sheet = Image.new("RGB", (count * size, LABEL_HEIGHT + views * size), (255, 255, 255))
    sheet.paste(Image.fromarray(np.ascontiguousarray(grid)), (0, LABEL_HEIGHT))
    draw = ImageDraw.Draw(sheet)
    for column, frame in enumerate(frames):
        draw.text((column * size + 3, 2), f"{frame}  {frame / fps:.2f}s", fill=(60, 60, 60))
    return sheet


def gif_bytes(images: np.ndarray, fps: float) -> bytes:
    """An animated, looping GIF of [F, V, size, size, 3] frames (views side by side) at ``fps``."""
    frames = [Image.fromarray(np.ascontiguousarray(np.concatenate(list(views), axis=1))).quantize(
        colors=256, method=Image.Quantize.MEDIANCUT) for views in images]
    buffer = io.BytesIO()
    duration = max(20, int(round(100.0 / fps)) * 10)  # milliseconds, a whole number of centiseconds
    frames[0].save(buffer, format="GIF", save_all=True, append_images=frames[1:], duration=duration, loop=0,
                   disposal=1)
    return buffer.getvalue()
