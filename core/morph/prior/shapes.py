"""``ShapeSet``: the M same-topology shapes a prior is built from (the builder's input).

Sources (:mod:`.sources`: a folder of OBJ files, a plugin's sampler) make one; the builder
(:mod:`.build`) turns it into a linear model.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from ..errors import InvalidMeshError, TopologyMismatchError
from ..types import MeshTopology

__all__ = ["ShapeSet"]


@dataclass(eq=False)
class ShapeSet:
    """M shapes of one topology, plus the template's attributes, ready for the builder.

    Attributes:
        vertices: [M, N, 3] float, world frame (z-up, metres, facing −y).
        topology: the shared topology (polygons, UVs, skin weights, joint names, groups…).
        joints: [M, J, 3] float bone-head positions per shape, or None (unrigged).
        names: M labels of the shapes (file names, sample ids) for error messages.
        metadata: recorded in the prior file (source, sampler, seed, …).
    """

    vertices: torch.Tensor
    topology: MeshTopology
    joints: torch.Tensor | None = None
    names: tuple[str, ...] = ()
    metadata: dict = field(default_factory=dict)

    @property
    def num_shapes(self) -> int:
        return int(self.vertices.shape[0])

    def name_of(self, index: int) -> str:
        return self.names[index] if index < len(self.names) else f"shape {index}"

    def validate(self) -> None:
        """Raise a MorphError for inconsistent counts or non-finite values."""
        if self.vertices.ndim != 3 or self.vertices.shape[-1] != 3:
            raise InvalidMeshError(f"shape vertices must be [M, N, 3], got {tuple(self.vertices.shape)}")
        if self.vertices.shape[1] != self.topology.num_vertices:
            raise TopologyMismatchError(f"shapes have {self.vertices.shape[1]} vertices but the "
                                        f"template topology has {self.topology.num_vertices}")
        finite = torch.isfinite(self.vertices).flatten(1).all(dim=1)
        if not finite.all():
            bad = int(torch.nonzero(~finite)[0])
            raise InvalidMeshError(f"{self.name_of(bad)} has non-finite vertex coordinates; "
                                   f"fix or drop it")
        if self.joints is not None:
            expected = (self.num_shapes, len(self.topology.joint_names), 3)
            if tuple(self.joints.shape) != expected:
                raise InvalidMeshError(f"joints must be [M, J, 3] = {list(expected)} "
                                       f"(J from joint_names), got {list(self.joints.shape)}")
            if not torch.isfinite(self.joints).all():
                raise InvalidMeshError("joint positions contain non-finite values")
