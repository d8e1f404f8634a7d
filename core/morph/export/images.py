"""PNG images through PIL, written atomically.

Images are ``uint8 [H, W, 3]`` RGB arrays with row 0 at the top (the PNG convention). For a UDIM
texture that means row 0 is v = tile top and column 0 is u = tile left.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import write_bytes
from ..errors import InputFileError, InvalidMeshError
from ..arrays import as_numpy

__all__ = ["to_uint8_rgb", "encode_png", "write_png", "read_png", "texture_filename", "orm_filename",
           "encode_grey_png", "TEXTURE_KINDS"]


#: the texture kinds of a run folder's ``textures/``: baked albedo (sRGB); the ORM texture (occlusion,
#: roughness, metalness; linear) and its roughness and metalness alone (linear grey, for the OBJ's MTL)
TEXTURE_KINDS = ("albedo", "orm", "roughness", "metalness")


def texture_filename(tile: int, kind: str = "albedo") -> str:
    """Name of a UDIM tile's texture inside ``textures/``: ``<kind>.<tile>.png`` (kind: :data:`TEXTURE_KINDS`)."""
    if kind not in TEXTURE_KINDS:
        raise ValueError(f"texture kind {kind!r} is not one of {TEXTURE_KINDS}")
    return f"{kind}.{int(tile)}.png"


def orm_filename(tile: int) -> str:
    """Name of a UDIM tile's ORM texture (occlusion, roughness, metalness; linear) inside ``textures/``."""
    return texture_filename(tile, "orm")


def to_uint8_rgb(image: Any) -> np.ndarray:
    """PIL image, uint8 [H, W, 3] or float [H, W, 3] in [0, 1] (numpy or torch) -> uint8 [H, W, 3]."""
    if hasattr(image, "convert") and hasattr(image, "size"):  # a PIL image
        return np.asarray(image.convert("RGB"), dtype=np.uint8)
    array = as_numpy(image)
    if array.ndim != 3 or array.shape[2] not in (3, 4) or min(array.shape[:2]) < 1:
        raise InvalidMeshError(f"an image must be [H, W, 3] (row 0 = top), got shape {tuple(array.shape)}")
    array = array[..., :3]
    if array.dtype == np.uint8:
        return np.ascontiguousarray(array)
    if not np.issubdtype(array.dtype, np.floating):
        raise InvalidMeshError(f"an image must be uint8 or float in [0, 1], got dtype {array.dtype}")
    if not np.isfinite(array).all():
        raise InvalidMeshError("an image has non-finite values (NaN or inf); check the baked field")
    return np.round(np.clip(array, 0.0, 1.0) * 255.0).astype(np.uint8)


def encode_png(image: Any) -> bytes:
    """Encode an image (see :func:`to_uint8_rgb`) as PNG bytes."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(to_uint8_rgb(image)).save(buffer, format="PNG")
    return buffer.getvalue()


def encode_grey_png(image: Any) -> bytes:
    """Encode uint8 [H, W] values (one linear channel, e.g. roughness) as an 8-bit greyscale PNG."""
    from PIL import Image

    array = as_numpy(image)
    if array.ndim != 2 or array.dtype != np.uint8:
        raise InvalidMeshError(f"a greyscale image must be uint8 [H, W], got {array.dtype} {tuple(array.shape)}")
    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(array)).save(buffer, format="PNG")
    return buffer.getvalue()


def write_png(path: str | Path, image: Any) -> Path:
    """Write ``image`` atomically as a PNG file; returns ``path``."""
    return write_bytes(path, encode_png(image))


def read_png(path: str | Path) -> np.ndarray:
    """uint8 [H, W, 3] RGB pixels of a PNG file; unreadable files raise ``MorphError``."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as image:
            return np.array(image.convert("RGB"), dtype=np.uint8)  # a writable copy
    except (OSError, UnidentifiedImageError) as exc:
        raise InputFileError(f"cannot read image {path}: {exc}; the file is damaged or not a PNG") from exc
