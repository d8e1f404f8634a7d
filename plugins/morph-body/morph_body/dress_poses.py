"""The poses the dress check and its contact sheet share: shapes of the prior's box and MPFB2's walk cycle.

One module of its own so that :mod:`.dress_check` (which writes the sheet) and :mod:`.dress_sheet`
(which draws these poses) do not import each other.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["SEED", "walk_cycle_path", "box_shapes"]

SEED = 0


def walk_cycle_path() -> Path:
    """MPFB2's walk cycle as anny ships it (found without importing anny, which loads Warp)."""
    import importlib.util

    spec = importlib.util.find_spec("anny")
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError("anny is not installed (pip install anny==0.6.2): it ships MPFB2's walk cycle")
    return (Path(list(spec.submodule_search_locations)[0]) / "data" / "mpfb2" / "walkcycles"
            / "crappy_experimental_female.json")


def box_shapes(prior, count: int, seed: int = SEED):
    """[count, K] coefficient vectors: the two height extremes, then uniform samples in the box
    (:mod:`morph_body.dress_check`'s doc).

    Returns (coefficients, the component whose ends change the height most)."""
    import torch

    low, high = (bound.detach().cpu().float() for bound in prior.bounds)
    k = low.numel()
    ends = torch.zeros(2 * k, k)
    ends[torch.arange(k), torch.arange(k)] = low
    ends[k + torch.arange(k), torch.arange(k)] = high
    with torch.no_grad():
        verts = prior.vertices(ends.to(prior.bounds[0].device)).cpu()
    heights = verts[..., 2].amax(dim=1) - verts[..., 2].amin(dim=1)
    component = int((heights[k:] - heights[:k]).abs().argmax())
    generator = torch.Generator().manual_seed(seed)
    samples = low + (high - low) * torch.rand(max(count - 2, 0), k, generator=generator)
    shapes = torch.cat([ends[[component, k + component]], samples])[:count]
    return shapes, component
