"""Shape components as shape keys: one offset per component, scaled to the prior's box.

Key ``pcK`` holds ``vertices(b_k e_k) − vertices(0)`` ([N, 3], world frame, metres), b_k the
upper bound of component k: a slider at weight w adds w·b_k to pc_k, so from the mean shape
weight 1 is the box's upper edge (weight a_k / b_k its lower one). Offsets are taken at the mean
rather than at the run's shape so that they never ask the prior for a shape outside its box; for
a linear prior (every shipped one) they are the same offsets wherever they are taken, and
sliders add up exactly.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from ..errors import ConfigError
from ..arrays import as_numpy

__all__ = ["component_shape_keys"]


def component_shape_keys(prior: Any, count: int) -> dict[str, np.ndarray]:
    """``{"pc1": [N, 3], …}`` float32 offsets of the first ``count`` components (see module docstring)."""
    total = int(prior.num_coefficients)
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise ConfigError(f"run.export_shape_keys={count!r} must be a whole number ≥ 0 (0 writes no shape keys)")
    if count > total:
        raise ConfigError(f"run.export_shape_keys={count} asks for more shape keys than the prior has components "
                          f"({total}); use at most {total}")
    if count == 0:
        return {}
    upper = prior.bounds[1].detach().float()
    coefficients = torch.zeros(count + 1, total, dtype=upper.dtype, device=upper.device)
    coefficients[torch.arange(1, count + 1), torch.arange(count)] = upper[:count]
    with torch.no_grad():
        verts = as_numpy(prior.vertices(coefficients), np.float64)
    return {f"pc{k + 1}": (verts[k + 1] - verts[0]).astype(np.float32) for k in range(count)}
