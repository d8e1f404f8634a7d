"""Views in, CLIP ``pixel_values`` out, on the PIL/uint8 path.

Views come as ``[V, 3, H, W]`` float in [0, 1] (numpy or torch — a torch tensor is converted
through its own ``.detach().cpu().numpy()``, so torch is never imported here), ``[V, 3, H, W]``
uint8, or a sequence of PIL images. They are quantised to uint8 and resized with PIL's bicubic
filter, as CLIP's own preprocessing does: a float (torch antialiased) resize differs from it by
up to 0.015 per pixel, which moves reported scores.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from PIL import Image

from morph.errors import CheckpointError, UsageError

from .folder import Preprocessing

__all__ = ["views_to_uint8", "pixel_values"]

_RESAMPLE = {"bicubic": Image.Resampling.BICUBIC, "bilinear": Image.Resampling.BILINEAR,
             "nearest": Image.Resampling.NEAREST, "lanczos": Image.Resampling.LANCZOS}
# float views may carry rendering round-off just outside [0, 1]; anything beyond this is a mistake
_RANGE_SLACK = 1e-3


def _to_numpy(views: Any) -> np.ndarray:
    if hasattr(views, "detach") and hasattr(views, "cpu"):  # a torch tensor, without importing torch
        views = views.detach().cpu()
        if not str(views.dtype).endswith("uint8"):
            views = views.float()  # bfloat16/float16 have no (or a lossy) numpy twin
        return views.numpy()
    return np.asarray(views)


def views_to_uint8(views: Any) -> np.ndarray:
    """Views -> ``[V, H, W, 3]`` uint8 RGB (row 0 = top).

    Accepts ``[V, 3, H, W]`` float in [0, 1] or uint8 (numpy or torch), ``[3, H, W]`` for one
    view, or a sequence of PIL images.
    """
    if isinstance(views, (list, tuple)) and views and all(isinstance(v, Image.Image) for v in views):
        return np.stack([np.asarray(v.convert("RGB")) for v in views])
    array = _to_numpy(views)
    if array.ndim == 3:
        array = array[None]
    if array.ndim != 4 or array.shape[1] != 3 or array.shape[0] == 0 or min(array.shape[2:]) == 0:
        raise UsageError(f"views must be [V, 3, H, W] (RGB, channels first, V >= 1); got shape "
                         f"{tuple(array.shape)}. Pass renders as [V, 3, H, W] floats in [0, 1]")
    if array.dtype == np.uint8:
        return np.ascontiguousarray(array.transpose(0, 2, 3, 1))
    if not np.issubdtype(array.dtype, np.floating):
        raise UsageError(f"views of dtype {array.dtype} are not supported; pass floats in [0, 1] or uint8")
    if not np.isfinite(array).all():
        raise UsageError("views contain NaN or inf values; check the renderer output")
    low, high = float(array.min()), float(array.max())
    if low < -_RANGE_SLACK or high > 1 + _RANGE_SLACK:
        raise UsageError(f"float views must lie in [0, 1]; got values in [{low:.4g}, {high:.4g}]. "
                         f"Divide 0–255 images by 255 or pass them as uint8")
    quantised = np.rint(np.clip(array, 0.0, 1.0) * 255.0).astype(np.uint8)
    return np.ascontiguousarray(quantised.transpose(0, 2, 3, 1))


def _resize_shortest_edge(image: Image.Image, shortest_edge: int, resample: Image.Resampling) -> Image.Image:
    # same rounding as CLIP's image processor: the long side is int(shortest * long / short)
    width, height = image.size
    if width <= height:
        size = (shortest_edge, int(shortest_edge * height / width))
    else:
        size = (int(shortest_edge * width / height), shortest_edge)
    return image if size == image.size else image.resize(size, resample=resample)


def _center_crop(image: np.ndarray, height: int, width: int) -> np.ndarray:
    """[H, W, 3] -> [height, width, 3], zero-padded where the image is smaller (as CLIP's processor)."""
    h, w = image.shape[:2]
    if h < height or w < width:
        padded = np.zeros((max(h, height), max(w, width), 3), dtype=image.dtype)
        top, left = (padded.shape[0] - h) // 2, (padded.shape[1] - w) // 2
        padded[top:top + h, left:left + w] = image
        image, (h, w) = padded, padded.shape[:2]
    top, left = (h - height) // 2, (w - width) // 2
    return image[top:top + height, left:left + width]


def pixel_values(views: Any, preprocessing: Preprocessing) -> np.ndarray:
    """Views (see :func:`views_to_uint8`) -> ``[V, 3, crop_h, crop_w]`` float32, normalised for CLIP."""
    resample = _RESAMPLE.get(preprocessing.resample)
    if resample is None:
        raise CheckpointError(f"unknown resample filter {preprocessing.resample!r} in clip.json; "
                         f"use one of {sorted(_RESAMPLE)}")
    mean = np.asarray(preprocessing.mean, dtype=np.float32)
    std = np.asarray(preprocessing.std, dtype=np.float32)
    out = []
    for view in views_to_uint8(views):
        resized = _resize_shortest_edge(Image.fromarray(view, "RGB"), preprocessing.shortest_edge, resample)
        cropped = _center_crop(np.asarray(resized), preprocessing.crop_height, preprocessing.crop_width)
        scaled = cropped.astype(np.float32) * np.float32(1.0 / 255.0)
        out.append(((scaled - mean) / std).transpose(2, 0, 1))
    return np.ascontiguousarray(np.stack(out), dtype=np.float32)
