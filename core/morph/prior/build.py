"""The 3DMM builder (thesis §4.2): M same-topology shapes -> a linear prior with an AABB.

    s̄ = mean of the shapes,  ΔS = [s_i − s̄]  (M × 3N, no standardisation)
    ΔS = U Σ Vᵀ (SVD);  q_k = V[:, k] (orthonormal PCs),  c_ik = ΔS_i · q_k (projections)
    a_k = min_i c_ik < 0 < b_k = max_i c_ik  (the axis-aligned bounding box of the data)

Options (the thesis ablations and conventions):
    ``basis="raw"``: the first K difference vectors ΔS_i themselves span the space; the AABB is
        then trivially [0, 1] per shape (the mean is a corner of its box, not the centre).
    ``sigma_units=True``: PCs scaled by σ_k = Σ_k / √(M − 1), so a coefficient of 1 is one
        standard deviation of the data (as ICT FaceKit's modes are); the bounds scale alike.

Joints (bone heads), when the shapes carry them, follow the shape through a linear map fitted
on the same data: ``joint_basis[k] = Σ_i c_ik ΔJ_i / Σ_i c_ik²`` — the least-squares fit, since
the projections of different components are orthogonal (ΔS q_k ⟂ ΔS q_l). Every generated body
gets its own skeleton. Helper points (``ShapeSet.helpers``: template points the mesh lacks, e.g.
MakeHuman's helper geometry that garments bind to) are carried by the same weights, so every
coefficient vector has its full template, not just the mean; for shapes in the span of the kept
components (K = M − 1, or data of lower rank) the helpers are reproduced exactly.
"""

from __future__ import annotations

from pathlib import Path

import torch

from ..errors import ConfigError, InvalidMeshError
from .file import LinearModel, save_prior
from .progress import ProgressCallback, no_progress
from .shapes import ShapeSet
from .sources import load_shape_source

__all__ = ["BASES", "build_linear_model", "project_shapes", "reconstruction_error",
           "build_prior"]

BASES = ("pca", "raw")
RANK_TOLERANCE = 1e-6


def _check_components(num_components: int, available: int, what: str) -> None:
    if num_components < 1:
        raise ConfigError(f"number of components must be >= 1, got {num_components}")
    if num_components > available:
        raise ConfigError(f"-k {num_components} is more than the data allows: {what}; "
                          f"use -k {available} or add shapes")


def _pca(deltas: torch.Tensor, num_components: int, num_shapes: int):
    """deltas [M, D] float64 -> (components [K, D], projections [M, K], singular values [M])."""
    _, singular, vt = torch.linalg.svd(deltas, full_matrices=False)
    # Directions a million times weaker than the strongest are rounding noise (of the input
    # files, and below the float32 precision the prior is stored in), not shape variation.
    rank = int((singular > RANK_TOLERANCE * singular[0]).sum())
    _check_components(num_components, rank, f"{num_shapes} shapes span {rank} independent "
                                            f"directions (at most M − 1 = {num_shapes - 1})")
    components = vt[:num_components]
    # Deterministic signs: the largest-magnitude entry of every component is positive.
    pivots = components.abs().argmax(dim=1)
    signs = torch.sign(components[torch.arange(num_components), pivots])
    components = components * signs[:, None]
    return components, deltas @ components.T, singular


def build_linear_model(shapes: ShapeSet, num_components: int = 100, basis: str = "pca",
                       sigma_units: bool = False, name: str = "",
                       progress: ProgressCallback = no_progress) -> LinearModel:
    """PCA (or raw difference vectors) of ``shapes`` with the AABB of the projected data."""
    if basis not in BASES:
        raise ConfigError(f"unknown basis {basis!r}; choose one of {', '.join(BASES)}")
    shapes.validate()
    count = shapes.num_shapes
    if count < 2:
        raise InvalidMeshError(f"a prior needs at least 2 shapes, got {count}")
    stage = f"{basis.upper()} of {count} shapes"
    progress(stage, 0, 0)
    data = shapes.vertices.reshape(count, -1).double()
    mean = data.mean(dim=0)
    deltas = data - mean
    metadata = dict(shapes.metadata)
    if basis == "pca":
        components, coeffs, singular = _pca(deltas, num_components, count)
        variance = singular.square()
        ratio = (variance / variance.sum())[:num_components]
        units = "orthonormal"
        if sigma_units:
            sigma = singular[:num_components] / (count - 1) ** 0.5
            components, coeffs, units = components * sigma[:, None], coeffs / sigma, "sigma"
        lower, upper = coeffs.min(dim=0).values, coeffs.max(dim=0).values
        metadata.update(explained_variance=[round(float(r), 10) for r in ratio],
                        explained_variance_total=float(ratio.sum()))
    else:
        _check_components(num_components, count, f"the raw basis has one vector per shape ({count})")
        components, coeffs = deltas[:num_components], torch.eye(count, num_components, dtype=deltas.dtype)
        lower, upper = torch.zeros(num_components), torch.ones(num_components)
        units = "raw"
        metadata.update(explained_variance=None, explained_variance_total=None)
    weights = coeffs / coeffs.square().sum(dim=0).clamp_min(1e-30)  # [M, K]
    joint_mean, joint_basis = _carried(shapes.joints, weights)
    helper_mean, helper_basis = _carried(shapes.helpers, weights)
    residual = deltas - coeffs @ components
    metadata.update(name=name or metadata.get("name", ""), basis=basis, basis_units=units,
                    num_shapes=count, num_components=num_components,
                    train_reconstruction_rms_m=float(residual.square().reshape(count, -1, 3)
                                                     .sum(-1).mean().sqrt()))
    progress(stage, 1, 1)
    return LinearModel(mean=mean.float().reshape(-1, 3),
                       basis=components.float().reshape(num_components, -1, 3),
                       lower=lower.float(), upper=upper.float(), topology=shapes.topology,
                       joint_mean=joint_mean, joint_basis=joint_basis, helper_mean=helper_mean,
                       helper_basis=helper_basis, template_map=_template_map(shapes), metadata=metadata)


def _carried(points: torch.Tensor | None, weights: torch.Tensor):
    """Points [M, P, 3] that follow the shapes -> (mean [P, 3], basis [K, P, 3]) float32, or (None, None).

    ``weights`` [M, K]: c_ik / Σ_i c_ik², the least-squares map from the projections (module doc).
    """
    if points is None:
        return None, None
    flat = points.reshape(points.shape[0], -1).double()
    mean = flat.mean(dim=0)
    basis = (weights.T @ (flat - mean)).float().reshape(weights.shape[1], -1, 3)
    return mean.float().reshape(-1, 3), basis


def _template_map(shapes: ShapeSet) -> torch.Tensor | None:
    return None if shapes.template_map is None else shapes.template_map.detach().cpu().long().clone()


def project_shapes(model: LinearModel, vertices: torch.Tensor) -> torch.Tensor:
    """Least-squares coefficients of shapes in the model's basis: [M, N, 3] -> [M, K] (no box)."""
    basis = model.basis.double().reshape(model.num_coefficients, -1)  # [K, 3N]
    deltas = (vertices.double() - model.mean.double()).reshape(vertices.shape[0], -1)
    return torch.linalg.lstsq(basis.T, deltas.T).solution.T.float()


def reconstruction_error(model: LinearModel, vertices: torch.Tensor, clip: bool = True) -> dict:
    """Per-vertex distance between shapes and their projection (clipped into the box if ``clip``).

    Returns {"mean_mm", "rms_mm", "max_mm"} over all vertices of all shapes.
    """
    coeffs = project_shapes(model, vertices)
    if clip:
        coeffs = torch.maximum(torch.minimum(coeffs, model.upper), model.lower)
    fitted = model.mean + torch.einsum("mk,knc->mnc", coeffs, model.basis)
    distance = (fitted.double() - vertices.double()).norm(dim=-1) * 1e3
    return {"mean_mm": float(distance.mean()), "rms_mm": float(distance.square().mean().sqrt()),
            "max_mm": float(distance.max())}


def build_prior(source: str, output: str | Path, num_components: int = 100, basis: str = "pca",
                sigma_units: bool = False, name: str = "", num_shapes: int | None = None,
                seed: int | None = None, progress: ProgressCallback = no_progress,
                overwrite: bool = False) -> LinearModel:
    """``morph prior build``: read or sample the shapes of ``source``, build, write ``output``.

    ``source``: a folder of same-topology OBJ files, or ``sampler:<geometry plugin>`` (a plugin
    class with ``sample_shapes(num_shapes, seed, progress)``). Nothing is written on error. An
    existing ``output`` is an ``OutputExistsError`` (before any shape loads) unless ``overwrite``.
    """
    from ..owned_folder import claim_file

    output = Path(output)
    if output.suffix != ".safetensors":
        raise ConfigError(f"prior files end in .safetensors, got -o {output}")
    with claim_file(output, "morph prior build", overwrite, noun="prior file", example="my_prior.safetensors"):
        shapes = load_shape_source(source, num_shapes=num_shapes, seed=seed, progress=progress)
        model = build_linear_model(shapes, num_components=num_components, basis=basis,
                                   sigma_units=sigma_units, name=name or output.stem, progress=progress)
        save_prior(output, model)
    return model
