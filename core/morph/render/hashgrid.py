"""Multi-resolution hash-grid encoding (InstantNGP, Müller et al. 2022) in plain torch.

tinycudann, the usual implementation, is not installable here and has no CPU path, so the
encoding is written with torch ops. Level l has scale s_l = base · b^l − 1 and the grid is
offset by ½, as in tinycudann; the 8 corners of the voxel around a point are indexed densely on
coarse levels whose grid fits the table, and by the spatial hash ``x ⊕ y·2654435761 ⊕
z·805459861 mod T`` elsewhere. Corner indices are built per axis and combined by broadcasting
(8× less index arithmetic), and a custom autograd function gathers the table rows once and
scatters gradients with one ``index_add_`` (``embedding_bag``'s backward sorts and was 5×
slower here). Gradients reach the table and, through the trilinear weights, the points.

The torch formulation is bound by memory traffic, so fused kernels replace it where they can
(the op ``hashgrid_encode`` of :mod:`morph.kernels`; :func:`hashgrid_backend` says which runs):
on the CPU numba loops (:mod:`morph.kernels.hashgrid_encode`, about 10× faster, bit-identical
for any thread count), on CUDA Triton kernels (:mod:`morph.kernels.hashgrid_encode_triton`;
the table gradient by atomic adds, so not bitwise deterministic — under
``torch.use_deterministic_algorithms`` the torch formulation, deterministic there, runs instead).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from .. import kernels
from ..errors import ConfigError
from ..kernels import hashgrid_encode

__all__ = ["HashGridEncoding", "hashgrid_backend"]

BACKENDS = ("auto", "torch", "numba", "triton")
#: a backend as the registry's choice of implementation
_CHOICES = {"auto": "auto", "torch": "reference", "numba": "cpu", "triton": "cuda"}
_BACKENDS = {"reference": "torch", "cpu": "numba", "cuda": "triton"}

_PRIMES = (1, 2654435761, 805459861)


class _WeightedLookup(torch.autograd.Function):
    """Σ_c weights[m, c] · table[index[m, c]]: [M, 8] int64 × [M, 8] -> [M, F]."""

    @staticmethod
    def forward(ctx, table: torch.Tensor, index: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
        rows = table.index_select(0, index.reshape(-1)).reshape(*index.shape, table.shape[1])
        ctx.save_for_backward(index, weights, rows if ctx.needs_input_grad[2] else None)
        ctx.table_rows = table.shape[0]
        return torch.bmm(weights.unsqueeze(1), rows).squeeze(1)

    @staticmethod
    def backward(ctx, grad_output: torch.Tensor):
        index, weights, rows = ctx.saved_tensors
        grad_table = grad_weights = None
        if ctx.needs_input_grad[0]:
            contributions = (weights.unsqueeze(-1) * grad_output.unsqueeze(1)).reshape(-1, grad_output.shape[1])
            grad_table = torch.zeros(ctx.table_rows, grad_output.shape[1], dtype=grad_output.dtype,
                                     device=grad_output.device)
            grad_table.index_add_(0, index.reshape(-1), contributions)
        if rows is not None:
            grad_weights = torch.bmm(rows, grad_output.unsqueeze(-1)).squeeze(-1)
        return grad_table, None, grad_weights


class HashGridEncoding(nn.Module):
    """Points in [0, 1]³ -> [P, levels · features_per_level] features.

    Args:
        levels, features_per_level, base_resolution, per_level_scale, log2_table_size: as in
            InstantNGP (the thesis: 16, 2, 16, 1.447, 19).
        chunk: points per step of the torch formulation when no gradient is needed (baking);
            with gradients all points go at once, so the table gradient is built once.
        backend: "auto" (float32 tables: numba loops on the CPU where numba is installed, Triton
            kernels on CUDA where triton is, torch ops elsewhere), "torch", "numba" or "triton"
            (CUDA tensors, or CPU tensors under ``TRITON_INTERPRET=1``).
    """

    def __init__(self, levels: int = 16, features_per_level: int = 2, base_resolution: int = 16,
                 per_level_scale: float = 1.447, log2_table_size: int = 19, chunk: int = 1 << 16,
                 backend: str = "auto"):
        super().__init__()
        if backend not in BACKENDS:
            raise ConfigError(f"hash grid backend must be auto, torch, numba or triton; got {backend!r}")
        if backend == "numba" and not kernels.available("cpu"):
            raise ConfigError("hash grid backend 'numba' needs numba: pip install numba, or use backend='auto'")
        if backend == "triton" and not kernels.available("cuda"):
            raise ConfigError("hash grid backend 'triton' needs triton (PyTorch's CUDA wheels ship it; "
                              "else pip install triton), or use backend='auto'")
        self.backend = backend
        if levels < 1 or features_per_level < 1 or base_resolution < 2 or per_level_scale < 1:
            raise ConfigError(f"hash grid needs levels >= 1, features >= 1, base_resolution >= 2 and "
                              f"per_level_scale >= 1; got {levels}, {features_per_level}, "
                              f"{base_resolution}, {per_level_scale}")
        if not 8 <= log2_table_size <= 26:
            raise ConfigError(f"appearance.log2_table_size must lie in [8, 26]; got {log2_table_size}")
        self.levels, self.features_per_level = levels, features_per_level
        self.table_size = 1 << log2_table_size
        self.chunk = chunk
        scales = [base_resolution * per_level_scale ** level - 1 for level in range(levels)]
        resolutions = [math.ceil(scale) + 2 for scale in scales]
        self.num_dense = sum(resolution ** 3 <= self.table_size for resolution in resolutions)
        # as tinycudann: a dense level holds only its resolution³ rows, a hashed level T rows
        sizes = [min(resolution ** 3, self.table_size) for resolution in resolutions]
        offsets = [sum(sizes[:level]) for level in range(levels)]
        self.register_buffer("scales", torch.tensor(scales, dtype=torch.float32), persistent=False)
        self.register_buffer("resolutions", torch.tensor(resolutions, dtype=torch.int64), persistent=False)
        self.register_buffer("level_offsets", torch.tensor(offsets, dtype=torch.int64), persistent=False)
        # InstantNGP's initialisation: small uniform features, so the MLP starts near its bias.
        self.table = nn.Parameter(torch.empty(sum(sizes), features_per_level).uniform_(-1e-4, 1e-4))
        self._table_report = hashgrid_encode.TableGradientReport()  # what the CPU backward found

    @property
    def output_dim(self) -> int:
        return self.levels * self.features_per_level

    def _corner_indices(self, grid: torch.Tensor) -> torch.Tensor:
        """[P, L, 2, 2, 2] table rows (z, y, x corner bits) of the voxels with lowest corner ``grid`` [P, L, 3]."""
        step = torch.arange(2, device=grid.device)
        x, y, z = (grid[..., axis, None] + step for axis in range(3))  # each [P, L, 2]
        dense, hashed = slice(0, self.num_dense), slice(self.num_dense, self.levels)
        parts = []
        if self.num_dense:
            resolution = self.resolutions[dense][None, :, None]
            yd, zd = y[:, dense] * resolution, z[:, dense] * resolution * resolution
            parts.append(zd[..., :, None, None] + yd[..., None, :, None] + x[:, dense, None, None, :])
        if self.num_dense < self.levels:
            mask = self.table_size - 1  # products masked early: the hash keeps only the low bits
            yh, zh = (y[:, hashed] * _PRIMES[1]) & mask, (z[:, hashed] * _PRIMES[2]) & mask
            parts.append((zh[..., :, None, None] ^ yh[..., None, :, None] ^ x[:, hashed, None, None, :]) & mask)
        index = parts[0] if len(parts) == 1 else torch.cat(parts, dim=1)
        return index + self.level_offsets[None, :, None, None, None]

    def _encode(self, points: torch.Tensor) -> torch.Tensor:
        position = points[:, None, :] * self.scales[None, :, None] + 0.5  # [P, L, 3]
        grid = torch.floor(position.detach())
        fraction = position - grid
        index = self._corner_indices(grid.long())
        wx, wy, wz = (torch.stack([1 - fraction[..., axis], fraction[..., axis]], dim=-1) for axis in range(3))
        weights = (wz[..., :, None] * wy[..., None, :]).unsqueeze(-1) * wx[..., None, None, :]
        count = points.shape[0] * self.levels
        features = _WeightedLookup.apply(self.table, index.reshape(count, 8), weights.reshape(count, 8))
        return features.reshape(points.shape[0], self.output_dim)

    def active_backend(self, points: torch.Tensor) -> str:
        """The implementation :meth:`forward` uses for these points: "numba", "triton" or "torch"."""
        return hashgrid_backend(points.device, self.table.dtype, self.backend)

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        """Encode [P, 3] points in [0, 1]³ (clamped) -> [P, levels · features_per_level] float32."""
        points = points.to(self.table.dtype).clamp(0.0, 1.0)
        if self.backend != "auto":
            hashgrid_backend(points.device, self.table.dtype, self.backend)  # a forced kernel that cannot run raises
        return kernels.dispatch("hashgrid_encode", self, points, choice=_CHOICES[self.backend])

    def reference(self, points: torch.Tensor) -> torch.Tensor:
        """The torch formulation of :meth:`forward` (clamped points of the table's dtype)."""
        needs_grad = torch.is_grad_enabled() and (self.table.requires_grad or points.requires_grad)
        if needs_grad or points.shape[0] <= self.chunk:
            return self._encode(points)
        return torch.cat([self._encode(part) for part in points.split(self.chunk)])

    def fused(self, points: torch.Tensor) -> torch.Tensor:
        """The numba kernels' :meth:`forward` (float32 CPU points)."""
        return hashgrid_encode.fused_lookup(points, self.table, self.scales, self.resolutions, self.level_offsets,
                                            self.num_dense, self.table_size, self._table_report)

    def gradient_finiteness(self) -> dict[nn.Parameter, bool]:
        """{table: whether its gradient is all finite} when the CPU backward wrote ``table.grad`` as
        it is now and said so on the way (:class:`morph.kernels.hashgrid_encode.TableGradientReport`);
        else {} (then the caller checks the gradient itself)."""
        grad = self.table.grad
        finite = None if grad is None else self._table_report.finite(grad)
        return {} if finite is None else {self.table: finite}

    def fused_triton(self, points: torch.Tensor) -> torch.Tensor:
        """The Triton kernels' :meth:`forward` (float32 CUDA points, or any under ``TRITON_INTERPRET=1``)."""
        from ..kernels import hashgrid_encode_triton

        return hashgrid_encode_triton.fused_lookup(points, self.table, self.scales, self.resolutions,
                                                   self.level_offsets, self.num_dense, self.table_size)


def _hashgrid_encode_case() -> kernels.KernelCase:
    """Dense and hashed levels, a random table (the default initialisation hides differences)."""
    from .probe_scene import seeded

    encoding = HashGridEncoding(levels=6, base_resolution=8, log2_table_size=12)
    with torch.no_grad():
        encoding.table.copy_(torch.randn(encoding.table.shape, generator=seeded(2)))
    points = torch.rand(3000, 3, generator=seeded(3)).requires_grad_(True)
    return kernels.KernelCase(args=(encoding, points), grad=(1,), parameters=(encoding.table,), rtol=1e-4,
                              atol=1e-5, thread_identical=True)


kernels.register(kernels.Kernel(
    "hashgrid_encode", reference=HashGridEncoding.reference, cpu=HashGridEncoding.fused,
    cuda=HashGridEncoding.fused_triton, dtypes=(torch.float32,),
    serves=lambda encoding, points: points.dtype == encoding.table.dtype,
    # atomic adds are not deterministic; torch's index_add_ is under use_deterministic_algorithms
    cuda_serves=lambda: not torch.are_deterministic_algorithms_enabled(),
    case=_hashgrid_encode_case, modules=("morph.kernels.hashgrid_encode",)))


def _triton_interpreted() -> bool:
    import os

    return os.environ.get("TRITON_INTERPRET", "0") not in ("", "0")


def hashgrid_backend(device: torch.device | str = "cpu", dtype: torch.dtype = torch.float32,
                     backend: str = "auto") -> str:
    """Which implementation a hash grid with ``backend`` runs on ``device`` / table ``dtype``.

    Returns "numba" (fused CPU loops), "triton" (fused CUDA kernels) or "torch" (torch ops, the
    reference); raises ConfigError when an explicitly requested kernel cannot run there.
    """
    device = torch.device(device)
    float32 = dtype == torch.float32
    if backend == "numba":
        if not (device.type == "cpu" and float32):
            raise ConfigError(f"hash grid backend 'numba' runs float32 on the CPU only (got {device}, {dtype}); "
                              "use backend='auto'")
        return "numba"
    if backend == "triton":
        if not float32 or not (device.type == "cuda" or _triton_interpreted()):
            raise ConfigError(f"hash grid backend 'triton' runs float32 on CUDA (or the CPU under "
                              f"TRITON_INTERPRET=1); got {device}, {dtype}; use backend='auto'")
        return "triton"
    return _BACKENDS[kernels.resolve("hashgrid_encode", device, dtype, _CHOICES[backend])]
