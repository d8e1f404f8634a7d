"""Does the hash grid's fused kernel on a device agree with the torch formulation? (``morph bench``'s check.)

:func:`hashgrid_agreement` evaluates the thesis' encoding (16 levels × 2 features, 2^19 rows per
level) on random points with the kernel ``backend="auto"`` picks there (numba on the CPU, Triton
on CUDA) and with torch ops, on the same table and device, and reports the largest differences
of the features and of both gradients, each relative to the largest reference value.
"""

from __future__ import annotations

import torch

from .hashgrid import HashGridEncoding, hashgrid_backend

__all__ = ["hashgrid_agreement", "AGREEMENT_TOLERANCE"]

#: largest relative difference accepted: float32 sums in another order (and, on CUDA, atomics)
AGREEMENT_TOLERANCE = 1e-4


def hashgrid_agreement(device: str | torch.device = "cpu", points: int = 20000, seed: int = 0,
                       log2_table_size: int = 19) -> dict:
    """``{"device", "backend", "points", "features", "table_gradient", "point_gradient", "agree"}``.

    The three error entries are max |kernel − torch| / max |torch|; ``agree`` is whether all are
    within :data:`AGREEMENT_TOLERANCE`. With ``backend`` "torch" (no kernel there) nothing is compared.
    """
    device = torch.device(device)
    generator = torch.Generator().manual_seed(seed)
    reference = HashGridEncoding(log2_table_size=log2_table_size, backend="torch").to(device)
    fused = HashGridEncoding(log2_table_size=log2_table_size, backend="auto").to(device)
    with torch.no_grad():  # larger than the InstantNGP initialisation, so differences are visible
        reference.table.copy_(torch.randn(reference.table.shape, generator=generator).to(device))
        fused.table.copy_(reference.table)
    query_points = torch.rand(points, 3, generator=generator).to(device)
    backend = hashgrid_backend(device)
    report = {"device": str(device), "backend": backend, "points": points}
    if backend == "torch":
        return {**report, "agree": None}
    results = []
    for encoding in (reference, fused):
        query = query_points.clone().requires_grad_(True)
        out = encoding(query)
        weights = torch.linspace(-1, 1, out.numel(), device=device).reshape(out.shape)
        results.append((out, *torch.autograd.grad((out * weights).sum(), [encoding.table, query])))
    for name, theirs, ours in zip(("features", "table_gradient", "point_gradient"), results[0], results[1]):
        theirs, ours = theirs.detach(), ours.detach()
        report[name] = float((ours - theirs).abs().max() / theirs.abs().max().clamp_min(1e-30))
    report["agree"] = all(report[name] <= AGREEMENT_TOLERANCE
                          for name in ("features", "table_gradient", "point_gradient"))
    return report
