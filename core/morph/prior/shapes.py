"""``ShapeSet``: the M same-topology shapes a prior is built from (the builder's input).

Sources (:mod:`.sources`: a folder of OBJ files, a plugin's sampler) make one; the builder
(:mod:`.build`) turns it into a linear model.

Helpers: a template can have more points than the mesh a prior draws — MakeHuman's base mesh
``hm08`` has 19,158 vertices, of which the body prior's mesh keeps 13,718; the rest (helper
geometry: tights, skirt, hair cap, eyelash strips, teeth, joint cubes) is what garments and hair
bind to. ``helpers`` carries those points per shape, and ``template_map`` says where every template
vertex sits in ``cat(vertices, helpers)``, so the builder can carry them through the PCA like joints.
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
        helpers: [M, H, 3] float, world frame: template points that are not vertices of
            ``topology`` (a base mesh's helper geometry), or None.
        template_map: [T] int64, given with ``helpers``: template vertex t is row
            ``template_map[t]`` of ``cat(vertices [N], helpers [H])`` (T = N + H for a
            permutation; any subset that includes every helper row is allowed).
    """

    vertices: torch.Tensor
    topology: MeshTopology
    joints: torch.Tensor | None = None
    names: tuple[str, ...] = ()
    metadata: dict = field(default_factory=dict)
    helpers: torch.Tensor | None = None
    template_map: torch.Tensor | None = None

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
        self._validate_helpers()

    def _validate_helpers(self) -> None:
        if self.helpers is None and self.template_map is None:
            return
        if self.helpers is None or self.template_map is None:
            given, missing = (("helpers", "template_map") if self.template_map is None
                              else ("template_map", "helpers"))
            raise InvalidMeshError(f"shapes have {given} but no {missing}: give both (template_map "
                                   f"[T] says where each template vertex is in cat(vertices, helpers)) "
                                   f"or neither")
        count, num_vertices = self.num_shapes, self.topology.num_vertices
        if self.helpers.ndim != 3 or self.helpers.shape[0] != count or self.helpers.shape[2] != 3:
            raise InvalidMeshError(f"helpers must be [M, H, 3] with M = {count} shapes, got "
                                   f"{list(self.helpers.shape)}")
        if not torch.isfinite(self.helpers).all():
            raise InvalidMeshError("helper positions contain non-finite values; fix or drop the shape")
        template_map = self.template_map
        if template_map.ndim != 1 or template_map.dtype != torch.int64:
            raise InvalidMeshError(f"template_map must be a [T] int64 tensor, got {list(template_map.shape)} "
                                   f"{template_map.dtype} (pass template_map.long())")
        rows = num_vertices + int(self.helpers.shape[1])
        outside = (template_map < 0) | (template_map >= rows)
        if outside.any():
            where = int(torch.nonzero(outside)[0])
            raise InvalidMeshError(f"template_map[{where}] = {int(template_map[where])} is not a row of "
                                   f"cat(vertices, helpers) (0 … {rows - 1}: {num_vertices} vertices then "
                                   f"{rows - num_vertices} helpers); fix the map")
        covered = torch.zeros(rows, dtype=torch.bool)
        covered[template_map] = True
        unused = torch.nonzero(~covered[num_vertices:]).squeeze(1)
        if unused.numel():
            raise InvalidMeshError(f"template_map never names helper {int(unused[0])} (row "
                                   f"{num_vertices + int(unused[0])}; {unused.numel()} of {rows - num_vertices} "
                                   f"helpers unused): map every helper to a template vertex, or drop the unused "
                                   f"helpers")
