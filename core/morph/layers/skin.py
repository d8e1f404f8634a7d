"""Skin weights of a layer from the body vertices it is bound to, and the body vertex nearest each template vertex.

The rule is MPFB2's (``ClothesService.interpolate_weights``): a layer vertex bound to template
vertices ``i, j, k`` with binding weights ``w`` gets, per joint, ``Σ_c w_c · weight(v_c, joint) / Σ_c w_c``.
morph then keeps what a skinned mesh can carry: negative sums (MakeHuman writes a few negative
binding weights) are dropped, the rows are renormalised to sum to 1, and only the rig's
``max_influences`` largest influences are kept (renormalised again), as the body's own rows are.

A template vertex that is not a body vertex (MakeHuman's helper geometry: tights, skirt, hair cap,
eyelash strips, teeth) has no weights of its own in a body prior, which keeps only the skin. It
takes the weights of the body vertex nearest to it on the template (:func:`nearest_body_vertex`):
the helpers are offset shells of the skin a few millimetres out (the tights around the legs, the
hair cap around the scalp, the lash strips on the lids), so the nearest skin vertex is the one the
artist would have painted the helper like, and it moves with the same bones.
"""

from __future__ import annotations

import numpy as np
import torch

from ..errors import TopologyMismatchError
from .binding import Binding

__all__ = ["layer_skin", "nearest_body_vertex"]


def nearest_body_vertex(template: np.ndarray | torch.Tensor,
                        template_body_index: np.ndarray | torch.Tensor) -> np.ndarray:
    """[T] int64: for each template vertex, the body vertex (index into the body, 0..N−1) nearest to it.

    Args:
        template: [T, 3] template vertices (any one shape, e.g. the mean), world frame.
        template_body_index: [N] the template index of each body vertex.

    A body vertex maps to itself. Brute force in chunks of helpers (``torch.cdist``): MakeHuman's
    ~5,800 helpers against ~13,400 skin vertices take well under a second, and morph carries no
    k-d tree library (scipy is not a dependency).
    """
    template = np.asarray(template.detach().cpu() if isinstance(template, torch.Tensor) else template, np.float64)
    body_index = np.asarray(template_body_index.cpu() if isinstance(template_body_index, torch.Tensor)
                            else template_body_index, np.int64)
    if body_index.size and (body_index.min() < 0 or body_index.max() >= len(template)):
        raise TopologyMismatchError(f"template_body_index refers to template vertex {int(body_index.max())}, but the "
                                    f"template has {len(template)} vertices")
    nearest = np.empty(len(template), dtype=np.int64)
    is_body = np.zeros(len(template), dtype=bool)
    is_body[body_index] = True
    nearest[body_index] = np.arange(len(body_index))
    helpers = np.flatnonzero(~is_body)
    if helpers.size:
        skin = torch.as_tensor(template[body_index])
        for start in range(0, helpers.size, 1024):
            chunk = torch.as_tensor(template[helpers[start:start + 1024]])
            nearest[helpers[start:start + 1024]] = torch.cdist(chunk, skin).argmin(dim=1).numpy()
    return nearest


def layer_skin(binding: Binding, skin_joints: torch.Tensor, skin_weights: torch.Tensor,
               template_to_body: np.ndarray, max_influences: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Skin weights of one layer's vertices (module doc).

    Args:
        binding: the layer's binding: [M, 3] template vertices (``indices``) and binding weights (``weights``).
        skin_joints: [N, I] int64 the body's joint per influence slot.
        skin_weights: [N, I] float the body's weights (rows sum to 1, zero-padded).
        template_to_body: [T] int64 the body vertex each template vertex takes its weights from
            (:func:`nearest_body_vertex`; a body vertex's own index).
        max_influences: the rig's influence count; rows keep at most this many (largest first).

    Returns:
        joints [M, max_influences] int64 and weights [M, max_influences] float32, rows summing to 1,
        zero-padded, slots in decreasing weight.
    """
    indices = np.asarray(binding.indices, np.int64)
    binding_weights = np.asarray(binding.weights, np.float64)
    if indices.size and indices.max() >= len(template_to_body):
        raise TopologyMismatchError(f"a layer vertex is bound to template vertex {int(indices.max())}, but the "
                                    f"template has {len(template_to_body)} vertices")
    body = np.asarray(template_to_body, np.int64)[indices]  # [M, 3] body vertices
    joints = skin_joints.detach().cpu().numpy().astype(np.int64)[body]  # [M, 3, I]
    values = skin_weights.detach().cpu().numpy().astype(np.float64)[body]  # [M, 3, I]
    total = binding_weights.sum(axis=1)
    total = np.where(np.abs(total) > 1e-12, total, 1.0)
    contribution = values * (binding_weights / total[:, None])[:, :, None]  # [M, 3, I]
    count = len(indices)
    num_joints = int(joints.max(initial=0)) + 1
    merged = np.zeros((count, num_joints))  # merged per joint (the same joint in several slots or corners adds up)
    rows = np.repeat(np.arange(count), joints.shape[1] * joints.shape[2])
    np.add.at(merged, (rows, joints.reshape(-1)), contribution.reshape(-1))
    merged = np.clip(merged, 0.0, None)
    order = np.argsort(-merged, axis=1, kind="stable")[:, :max_influences]
    kept = np.take_along_axis(merged, order, axis=1)
    sums = kept.sum(axis=1, keepdims=True)
    empty = sums[:, 0] <= 0
    if empty.any():  # every binding weight negative or zero: follow the first corner's body vertex
        first = body[empty, 0]
        own = np.zeros((int(empty.sum()), num_joints))
        np.add.at(own, (np.repeat(np.arange(len(first)), joints.shape[2]),
                        skin_joints.detach().cpu().numpy()[first].reshape(-1)),
                  skin_weights.detach().cpu().numpy()[first].reshape(-1))
        order[empty] = np.argsort(-own, axis=1, kind="stable")[:, :max_influences]
        kept[empty] = np.take_along_axis(own, order[empty], axis=1)
        sums = kept.sum(axis=1, keepdims=True)
    kept = kept / sums
    order = np.where(kept > 0, order, 0)
    if kept.shape[1] < max_influences:  # a rig with fewer joints than influence slots
        pad = ((0, 0), (0, max_influences - kept.shape[1]))
        kept, order = np.pad(kept, pad), np.pad(order, pad)
    return torch.as_tensor(order, dtype=torch.int64), torch.as_tensor(kept, dtype=torch.float32)
