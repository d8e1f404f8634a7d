"""The box activation of thesis Eqs. 4.9–4.10: unbounded z -> coefficients inside [a, b].

    σ(z) = a + (b − a)·sigmoid(z),   z_init = logit(−a / (b − a))  so that σ(z_init) = 0

It lives here once, not in every prior. ``clip=False`` is the thesis ablation without the
AABB: coefficients = z (z_init = 0).
"""

from __future__ import annotations

import torch

__all__ = ["box_activation", "box_inverse", "z_init"]


def box_activation(z: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor, clip: bool = True) -> torch.Tensor:
    """z: [..., K] -> coefficients [..., K]; lower/upper: [K] with lower < 0 < upper."""
    if not clip:
        return z
    # lerp, not a + (b − a)·s: it returns b exactly at s = 1 (a + (b − a) can round past b), so
    # coefficients never leave the box, even for saturated z.
    return torch.lerp(lower.to(z.dtype), upper.to(z.dtype), torch.sigmoid(z))


def box_inverse(coeffs: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor, clip: bool = True,
                eps: float = 1e-6) -> torch.Tensor:
    """Coefficients [..., K] -> z with ``box_activation(z) == coeffs`` (values clamped into the box)."""
    if not clip:
        return coeffs.clone()
    fraction = ((coeffs - lower) / (upper - lower)).clamp(eps, 1 - eps)
    return torch.logit(fraction)


def z_init(lower: torch.Tensor, upper: torch.Tensor, clip: bool = True) -> torch.Tensor:
    """[K] latent whose activation is exactly the mean shape (all coefficients 0)."""
    return box_inverse(torch.zeros_like(lower), lower, upper, clip=clip)
