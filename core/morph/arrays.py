"""Array conversion shared by the exporters, the run-folder writer and the viewer.

Exporters and the viewer take torch tensors (on any device, with or without grad) or anything
numpy reads, and work in numpy; :func:`as_numpy` is that one conversion.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["as_numpy"]


def as_numpy(array: Any, dtype=None) -> np.ndarray:
    """torch tensor (any device, with or without grad) or array-like -> numpy array."""
    if hasattr(array, "detach"):
        array = array.detach().cpu().numpy()
    return np.asarray(array, dtype=dtype)
