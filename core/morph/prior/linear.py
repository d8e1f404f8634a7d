"""``LinearPrior``: a GeometricPrior (and RiggedPrior) backed by a :class:`LinearModel`.

Plugins whose shapes are linear in their coefficients (PCA priors, ICT's σ-scaled modes)
subclass it and only say where the model comes from (``load_model``). Used as is, it reads the
prior file named by ``Config.path`` (e.g. one written by ``morph prior build``).

Template vertices: where the file carries helpers (:mod:`.file`), ``template_vertices(c)`` gives
the whole template the prior was built from (MakeHuman's ``hm08``: 19,158 points, the mesh's
13,718 among them) for any coefficients, in the template's own vertex order — what a binding
(``.mhclo``, :class:`morph.layers.LayerFit`) indexes. Without helpers the template is the mesh.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from ..errors import ConfigError
from .file import LinearModel, load_prior, prior_digest

__all__ = ["LinearPrior", "LinearPriorConfig"]


@dataclass
class LinearPriorConfig:
    """path: a morph prior file (.safetensors)."""

    path: str = ""  # a morph prior file (.safetensors)


class LinearPrior:
    """vertices(c) = mean + Σ_k c_k basis[k];  joints(c) = joint_mean + Σ_k c_k joint_basis[k].

    Subclasses set ``name``, ``description``, ``prompt_template``, a ``Config`` dataclass and
    implement ``load_model(config) -> (LinearModel, version)``.
    """

    name: ClassVar[str] = "linear"
    api_version: ClassVar[int] = 1
    description: ClassVar[str] = "A linear 3DMM read from a morph prior file"
    prompt_template: ClassVar[str] = "{prompt}"
    Config: ClassVar[type] = LinearPriorConfig

    def __init__(self, config=None, model: LinearModel | None = None, version: str = "") -> None:
        self.config = config if config is not None else self.Config()  # type: ignore[attr-defined]
        if model is None:
            model, version = self.load_model(self.config)
        self.model = model
        self.version = version
        self.topology = model.topology
        self.num_coefficients = model.num_coefficients
        self.bounds = (model.lower.float(), model.upper.float())
        self._mean = model.mean.float()
        self._basis = model.basis.float().reshape(model.num_coefficients, -1)  # [K, 3N]
        self._joint_mean = None if model.joint_mean is None else model.joint_mean.float()
        self._joint_basis = (None if model.joint_basis is None
                             else model.joint_basis.float().reshape(model.num_coefficients, -1))
        self._helper_mean = None if model.helper_mean is None else model.helper_mean.float()
        self._helper_basis = (None if model.helper_basis is None
                              else model.helper_basis.float().reshape(model.num_coefficients, -1))
        self._template_map = None if model.template_map is None else model.template_map.long()
        self._template_body_index = _template_body_index(model)

    @classmethod
    def from_file(cls, path, config=None) -> "LinearPrior":
        model = load_prior(path)
        return cls(config, model=model, version=prior_digest(path, model)[:16])

    def load_model(self, config) -> tuple[LinearModel, str]:
        path = getattr(config, "path", "")
        if not path:
            raise ConfigError(f"{type(self).__name__} needs a prior file: set its path "
                              f"(geometry.path=...), or the plugin must implement load_model")
        model = load_prior(path)
        return model, prior_digest(path, model)[:16]

    def to(self, device) -> "LinearPrior":
        self._mean, self._basis = self._mean.to(device), self._basis.to(device)
        self.bounds = (self.bounds[0].to(device), self.bounds[1].to(device))
        if self._joint_mean is not None:
            self._joint_mean, self._joint_basis = self._joint_mean.to(device), self._joint_basis.to(device)
        if self._helper_mean is not None:
            self._helper_mean, self._helper_basis = self._helper_mean.to(device), self._helper_basis.to(device)
            self._template_map = self._template_map.to(device)
        self._template_body_index = self._template_body_index.to(device)
        return self

    def vertices(self, coeffs: torch.Tensor) -> torch.Tensor:
        """coeffs [B, K] -> [B, N, 3] world frame (metres, z-up, facing −y)."""
        offsets = coeffs.to(self._basis.dtype) @ self._basis  # [B, 3N]
        return self._mean.unsqueeze(0) + offsets.view(coeffs.shape[0], -1, 3)

    def joints(self, coeffs: torch.Tensor) -> torch.Tensor:
        """coeffs [B, K] -> [B, J, 3] joint (bone head) positions for these shapes."""
        if self._joint_mean is None:
            raise NotImplementedError(f"prior {self.name!r} has no skeleton")
        offsets = coeffs.to(self._joint_basis.dtype) @ self._joint_basis
        return self._joint_mean.unsqueeze(0) + offsets.view(coeffs.shape[0], -1, 3)

    def template_vertices(self, coeffs: torch.Tensor) -> torch.Tensor:
        """coeffs [B, K] -> [B, T, 3] the template's vertices (mesh and helpers), world frame.

        ``cat(vertices(c), helpers(c))[:, template_map]``; without helpers, ``vertices(c)`` (T = N).
        Differentiable in ``coeffs`` (a fixed linear map).
        """
        vertices = self.vertices(coeffs)
        if self._helper_mean is None:
            return vertices
        offsets = coeffs.to(self._helper_basis.dtype) @ self._helper_basis  # [B, 3H]
        helpers = self._helper_mean.unsqueeze(0) + offsets.view(coeffs.shape[0], -1, 3)
        return torch.cat([vertices, helpers], dim=1)[:, self._template_map]

    @property
    def num_template_vertices(self) -> int:
        """T: the rows of :meth:`template_vertices` (N without helpers)."""
        return self.model.num_template_vertices

    @property
    def template_body_index(self) -> torch.Tensor:
        """[N] int64 (on the prior's device): the template index of each mesh vertex (identity without helpers).

        Turns template indices (a binding's ``delete_verts``) into mesh vertices:
        ``torch.isin(prior.template_body_index, delete_verts)`` masks the mesh vertices they hide.
        A mesh vertex the template leaves out (a subset map) is −1.
        """
        return self._template_body_index

    @property
    def is_rigged(self) -> bool:
        return self._joint_mean is not None

    # The humanoid capability (morph.protocols.HumanoidPrior), read from the prior file's
    # metadata where its builder recorded it; "" / {} otherwise (then is_humanoid() is False).
    @property
    def rig(self) -> str:
        """The rig's name (metadata ``rig``), "" if the file does not say."""
        return str(self.model.metadata.get("rig", ""))

    @property
    def rest_pose(self) -> str:
        """``"T"`` or ``"A"`` (metadata ``rest_pose``), "" if the file does not say."""
        return str(self.model.metadata.get("rest_pose", ""))

    @property
    def humanoid_bones(self) -> dict[str, str]:
        """Humanoid bone name -> joint name (metadata ``humanoid_bones``), {} without a map."""
        return dict(self.model.metadata.get("humanoid_bones", {}))


def _template_body_index(model: LinearModel) -> torch.Tensor:
    """[N] the template index of each mesh vertex (−1 where the map omits it; the first where it repeats)."""
    num_vertices = model.num_vertices
    if model.template_map is None:
        return torch.arange(num_vertices)
    template_map = model.template_map.long()
    template_index = torch.nonzero(template_map < num_vertices).squeeze(1)
    unset = int(template_map.numel())
    index = torch.full((num_vertices,), unset, dtype=torch.int64)
    index.scatter_reduce_(0, template_map[template_index], template_index, reduce="amin")
    return torch.where(index == unset, -1, index)
