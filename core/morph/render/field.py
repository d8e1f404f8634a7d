"""The appearance fields of a run: albedo over 3D position and background over view direction (thesis §4.3).

* :class:`AlbedoField`: rgb = sigmoid(MLP(hash_grid(x))), x in normalised object coordinates
  (the unit cube [−0.5, 0.5]³ of :func:`morph.render.cameras.normalization`), so the field
  follows the shape as it is optimised and bakes at the final shape's own positions.
* :class:`BackgroundField`: rgb = sigmoid(MLP(spherical_harmonics(view direction))), an
  environment map in the style of MVDream's neural background.

Both MLPs are one hidden layer of ``hidden`` units with ReLU (as tinycudann's fused MLP, but
with biases); on the CPU their backward is compiled (:mod:`morph.kernels.sigmoid_mlp`). ``parameter_groups()``
splits encoding and MLP parameters for their learning rates (thesis: encoding 0.01, MLPs 0.001).
"""

from __future__ import annotations

import torch
from torch import nn

from .. import kernels
from ..errors import ConfigError
from ..kernels.sigmoid_mlp import sigmoid_mlp_cpu
from .config import FieldConfig
from .hashgrid import HashGridEncoding

__all__ = ["AlbedoField", "BackgroundField", "spherical_harmonics", "sigmoid_mlp"]


def _parts(mlp: nn.Sequential) -> tuple[nn.Linear, nn.Linear] | None:
    """The two Linear layers of a ``Linear, ReLU, Linear`` stack with 3 outputs, or None for any other."""
    if len(mlp) == 3 and isinstance(mlp[0], nn.Linear) and isinstance(mlp[1], nn.ReLU) and \
            isinstance(mlp[2], nn.Linear) and mlp[2].out_features == 3 and mlp[0].bias is not None \
            and mlp[2].bias is not None:
        return mlp[0], mlp[2]
    return None


def _sigmoid_mlp_reference(mlp: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    return torch.sigmoid(mlp(x))


def _compiled_backward_serves(mlp: nn.Sequential, x: torch.Tensor) -> bool:
    """A ``Linear, ReLU, Linear`` stack with 3 outputs (the fields' rgb) on [P, I] inputs, under
    autograd, its tensors on one device with one dtype, one of them requiring grad."""
    parts = _parts(mlp)
    if parts is None or not torch.is_grad_enabled() or x.dim() != 2:
        return False
    tensors = (x, parts[0].weight, parts[0].bias, parts[1].weight, parts[1].bias)
    return kernels.same_float(*tensors) and any(t.requires_grad for t in tensors)


def _sigmoid_mlp_case() -> kernels.KernelCase:
    """An albedo-like MLP (8 inputs, 16 hidden, rgb) on more points than one chunk of the backward."""
    from .probe_scene import seeded

    torch.manual_seed(0)
    mlp = torch.nn.Sequential(torch.nn.Linear(8, 16), torch.nn.ReLU(inplace=True), torch.nn.Linear(16, 3))
    x = (torch.randn(5000, 8, generator=seeded(1)) * 2).requires_grad_(True)
    return kernels.KernelCase(args=(mlp, x), grad=(1,), parameters=tuple(mlp.parameters()), rtol=1e-4, atol=1e-5,
                              thread_identical=True)


kernels.register(kernels.Kernel(
    "sigmoid_mlp", reference=_sigmoid_mlp_reference, cpu=lambda mlp, x: sigmoid_mlp_cpu(*_parts(mlp), x),
    dtypes=(torch.float32,), serves=_compiled_backward_serves, case=_sigmoid_mlp_case,
    modules=("morph.kernels.sigmoid_mlp",)))


def sigmoid_mlp(mlp: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """``torch.sigmoid(mlp(x))`` for [P, I] -> [P, O]; on float32 CPU tensors of a ``Linear, ReLU,
    Linear`` stack with 3 outputs its backward is compiled (:mod:`morph.kernels.sigmoid_mlp`)."""
    return kernels.dispatch("sigmoid_mlp", mlp, x)


def _mlp(inputs: int, hidden: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inputs, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, 3))


class AlbedoField(nn.Module):
    """Albedo colour at 3D points: ``forward(points [P, 3] normalised object coords) -> rgb [P, 3] in (0, 1)``."""

    def __init__(self, config: FieldConfig | None = None):
        super().__init__()
        config = config or FieldConfig()
        if not config.grid_extent >= 1.0:
            raise ConfigError(f"appearance.grid_extent={config.grid_extent} must be >= 1 (the object's longest side "
                              f"is 1 and must fit the grid); use 1 (morph) or 2 (threestudio's radius-1 box)")
        self.config = config
        self.encoding = HashGridEncoding(config.levels, config.features_per_level, config.base_resolution,
                                         config.per_level_scale, config.log2_table_size)
        self.mlp = _mlp(self.encoding.output_dim, config.hidden)

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        if not self.config.position_gradient:
            points = points.detach()
        if self.config.grid_extent != 1.0:  # (the default skips the division: bit-identical to before)
            points = points / self.config.grid_extent
        features = self.encoding(points + 0.5)  # the unit cube (or the grid_extent cube) onto the grid's [0, 1]³
        return sigmoid_mlp(self.mlp, features)

    def parameter_groups(self) -> list[dict]:
        """``[{"name": "encoding", "params": [...]}, {"name": "mlp", "params": [...]}]`` for an optimiser."""
        return [{"name": "encoding", "params": list(self.encoding.parameters())},
                {"name": "mlp", "params": list(self.mlp.parameters())}]


# Real spherical harmonics up to band 3 (Sloan's constants, the order tinycudann uses).
def spherical_harmonics(directions: torch.Tensor, degree: int) -> torch.Tensor:
    """[P, degree²] real SH basis of unit [P, 3] directions, for degree (number of bands) 1–4."""
    if not 1 <= degree <= 4:
        raise ConfigError(f"appearance.background_sh_degree must lie in 1..4; got {degree}")
    x, y, z = directions.unbind(-1)
    xx, yy, zz, xy, yz, xz = x * x, y * y, z * z, x * y, y * z, x * z
    bands = [torch.full_like(x, 0.28209479177387814)]
    if degree > 1:
        bands += [-0.48860251190291987 * y, 0.48860251190291987 * z, -0.48860251190291987 * x]
    if degree > 2:
        bands += [1.0925484305920792 * xy, -1.0925484305920792 * yz,
                  0.94617469575755997 * zz - 0.31539156525251999,
                  -1.0925484305920792 * xz, 0.54627421529603959 * (xx - yy)]
    if degree > 3:
        bands += [0.59004358992664352 * y * (-3.0 * xx + yy), 2.8906114426405538 * xy * z,
                  0.45704579946446572 * y * (1.0 - 5.0 * zz), 0.3731763325901154 * z * (5.0 * zz - 3.0),
                  0.45704579946446572 * x * (1.0 - 5.0 * zz), 1.4453057213202769 * z * (xx - yy),
                  0.59004358992664352 * x * (-xx + 3.0 * yy)]
    return torch.stack(bands, dim=-1)


class BackgroundField(nn.Module):
    """Background colour by view direction: ``forward(directions [P, 3] world, unit) -> rgb [P, 3]``."""

    def __init__(self, config: FieldConfig | None = None):
        super().__init__()
        config = config or FieldConfig()
        self.degree = config.background_sh_degree
        spherical_harmonics(torch.zeros(1, 3), self.degree)  # validate the degree now, not mid-run
        self.mlp = _mlp(self.degree ** 2, config.hidden)

    def forward(self, directions: torch.Tensor) -> torch.Tensor:
        unit = nn.functional.normalize(directions.to(self.mlp[0].weight.dtype), dim=-1)
        return sigmoid_mlp(self.mlp, spherical_harmonics(unit, self.degree))

    def parameter_groups(self) -> list[dict]:
        """``[{"name": "mlp", "params": [...]}]``."""
        return [{"name": "mlp", "params": list(self.mlp.parameters())}]
