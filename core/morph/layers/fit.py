"""Fit a layer (a garment, hair, a proxy topology) to a body: each layer vertex from three body vertices.

The rule is MakeHuman's, as MPFB2 applies it (``src/mpfb/services/clothesservice.py``,
``ClothesService.fit_clothes_to_human``; the format: ``docs/fileformats/mhclo.md``), for a layer
vertex bound to template vertices ``i, j, k`` with weights ``w`` and offset ``d`` (file axes)::

    p = wi·v[i] + wj·v[j] + wk·v[k] + (dx·sx, dy·sy, dz·sz)
    s_axis = |v[A] − v[B]|_axis / D            (``axis_scale A B D`` of the binding; 1 where absent)

with ``v`` the body's current vertices and ``|·|_axis`` the distance on that axis of the file's
frame (MPFB2 reads MakeHuman's y and z from Blender's z and −y for the same reason). So an asset
follows the body's shape and its offsets grow with the body's width, height and depth.

Linear in the body's vertices, exactly: MPFB2's ``abs(v[A] − v[B])`` is replaced by
``σ·(v[A] − v[B])`` with the sign ``σ`` the difference has on the template (fixed when the fit is
built). Both agree on every body where A stays on the side of B it has on the template — the
reference pairs are opposite sides of the body (hips, shoulders, front and back), which no shape of
a body prior swaps — and the linear form makes the fit one fixed linear map (its gradient is the
same for every body, and a linear prior's components map through it).

Frames: :class:`BindingFrame` says how the file's axes and units sit in morph's world
(``world = metres_per_unit · file @ to_world``). The fit takes and returns world vertices and
applies the frame only to the per-axis distances and the offsets, so it works on a prior's output
as is (metres, z-up, any translation: the weights of a point sum to 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..errors import TopologyMismatchError
from ..frames import MORPH_TO_Y_UP
from .binding import Binding

__all__ = ["BindingFrame", "WORLD_FRAME", "Y_UP_DECIMETRES", "LayerFit"]


@dataclass(frozen=True)
class BindingFrame:
    """A binding file's axes and units in morph's world.

    Attributes:
        to_world: [3, 3] rotation, row vectors: ``world = metres_per_unit · file @ to_world``.
        metres_per_unit: the file's length unit in metres.
        name: how messages and docs name it.
    """

    to_world: np.ndarray
    metres_per_unit: float
    name: str

    def points_to_world(self, points: np.ndarray) -> np.ndarray:
        """[..., 3] file coordinates -> morph world (metres, z-up, facing −y)."""
        return self.metres_per_unit * (np.asarray(points, dtype=np.float64) @ self.to_world)

    def points_from_world(self, points: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`points_to_world`."""
        return (np.asarray(points, dtype=np.float64) @ self.to_world.T) / self.metres_per_unit


#: a binding written in morph's world already
WORLD_FRAME = BindingFrame(np.eye(3), 1.0, "morph world (z-up, metres)")
#: MakeHuman's files (``hm08``): y-up, facing +z, decimetres. The rotation is the y-up -> z-up one of
#: :mod:`morph.frames` (file (x, y, z) -> world (x, −z, y)), which is also anny's (``0.1 · Rx(90°)``).
Y_UP_DECIMETRES = BindingFrame(MORPH_TO_Y_UP.copy(), 0.1, "y-up, decimetres (MakeHuman hm08)")


class LayerFit(torch.nn.Module):
    """The fit of one binding: ``forward(body [B, N, 3]) -> layer [B, M, 3]``, world frame, linear.

    Args:
        binding: the layer's binding (:func:`morph.layers.read_binding`).
        template: [N, 3] the template's vertices in the world frame (any shape of it serves: it fixes
            only the sign of each reference difference, see the module doc, and N for the checks).
        frame: the binding file's frame (:data:`Y_UP_DECIMETRES` for MakeHuman).

    Raises ``TopologyMismatchError`` when the binding refers to a vertex the template lacks.
    """

    def __init__(self, binding: Binding, template: np.ndarray | torch.Tensor, frame: BindingFrame) -> None:
        super().__init__()
        template = np.asarray(template.detach().cpu() if isinstance(template, torch.Tensor) else template,
                              dtype=np.float64)
        if template.ndim != 2 or template.shape[1] != 3:
            raise TopologyMismatchError(f"template must be [N, 3] vertices, got shape {tuple(template.shape)}")
        self.num_template_vertices = int(template.shape[0])
        if binding.max_template_index >= self.num_template_vertices:
            raise TopologyMismatchError(
                f"{binding.path} binds to template vertex {binding.max_template_index}, but the template has "
                f"{self.num_template_vertices} vertices (basemesh {binding.basemesh!r}); fit it to a body whose "
                f"vertices include the template's helper geometry")
        self.name = binding.name or binding.path.stem
        to_world = np.asarray(frame.to_world, dtype=np.float64)
        first = np.array([s.first if s else 0 for s in binding.scales])
        second = np.array([s.second if s else 0 for s in binding.scales])
        # per file axis a: s_a = (v[A_a] − v[B_a]) · axis_gain[a] (+ 1 where the binding gives no reference)
        file_axis = to_world / frame.metres_per_unit  # row a: world vector -> file distance on axis a
        sign = np.sign(np.einsum("ac,ac->a", template[first] - template[second], file_axis))
        sign[sign == 0] = 1.0
        distance = np.array([s.distance if s else 1.0 for s in binding.scales])
        present = np.array([s is not None for s in binding.scales])
        gain = np.where(present, sign / distance, 0.0)[:, None] * file_axis  # [3 axes, 3 world]
        self.register_buffer("indices", torch.as_tensor(binding.indices), persistent=False)
        self.register_buffer("weights", torch.as_tensor(binding.weights), persistent=False)
        # offsets already turned into world directions and metres: [M, 3 axes, 3 world]
        world_offsets = binding.offsets[:, :, None] * (frame.metres_per_unit * to_world)[None]
        self.register_buffer("world_offsets", torch.as_tensor(world_offsets), persistent=False)
        self.register_buffer("first", torch.as_tensor(first), persistent=False)
        self.register_buffer("second", torch.as_tensor(second), persistent=False)
        self.register_buffer("gain", torch.as_tensor(gain), persistent=False)
        self.register_buffer("fixed_scale", torch.as_tensor((~present).astype(np.float64)), persistent=False)

    @property
    def num_vertices(self) -> int:
        """M, the layer's vertex count."""
        return int(self.indices.shape[0])

    def axis_scales(self, body: torch.Tensor) -> torch.Tensor:
        """[B, 3] the per-axis offset scales ``s`` of the module doc for ``body`` [B, N, 3]."""
        gain = self.gain.to(body)
        difference = body[:, self.first] - body[:, self.second]  # [B, 3 axes, 3 world]
        return torch.einsum("bac,ac->ba", difference, gain) + self.fixed_scale.to(body)

    def forward(self, body: torch.Tensor) -> torch.Tensor:
        """body: [B, N, 3] world vertices of the template's topology -> [B, M, 3] layer vertices, world."""
        if body.ndim != 3 or body.shape[1] != self.num_template_vertices or body.shape[2] != 3:
            raise TopologyMismatchError(f"layer {self.name!r} fits bodies of shape [B, {self.num_template_vertices}, 3], "
                                        f"got {tuple(body.shape)}")
        corners = body[:, self.indices]  # [B, M, 3 corners, 3]
        points = torch.einsum("bmkc,mk->bmc", corners, self.weights.to(body))
        offsets = torch.einsum("mac,ba->bmc", self.world_offsets.to(body), self.axis_scales(body))
        return points + offsets
