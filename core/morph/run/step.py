"""One optimisation step, written so that it waits for the device at most once.

    z ─σ_AABB─► coeffs ─prior─► verts ─render_views (albedo field, shading, background)─► rgb
      ─objective (SDS or reconstruction)─► loss ─backward─► finite? ─AdamW (masked)─► z, fields
      ─► one host transfer: loss, finite flag, gradient norms, timesteps ─► StepOutcome

A step whose loss or any gradient entry is non-finite is *skipped*: the optimiser does not move
(AdamW's fused kernel takes the finiteness flag as a tensor, ``found_inf``, and leaves the
parameters, its moments and its step count alone where it is set), and the gradients are
dropped, so nothing non-finite ever reaches the state or the outputs. No Python value is read
from a tensor before the end of the step: the numbers the log needs are gathered into one
tensor and copied to the host once, so a GPU step runs ahead of the host until that point
(the rasterizer's own data-dependent shapes aside; ``morph bench`` counts them).

Per-stage timing (``morph bench run``) is not done here: :mod:`morph.bench.stages` wraps the
session's components (prior, fields, objective, state) with timed proxies and calls this step.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from ..errors import RunError
from ..render.pipeline import render_views
from .session import RunSession

__all__ = ["StepOutcome", "optimisation_step"]


@dataclass
class StepOutcome:
    """What one step did: the log fields, and whether its update was applied."""

    loss: float
    t: list[int]
    grad_norm_uncond: float | None
    grad_norm_cond: float | None
    resolution: int
    skipped: bool
    #: σ(z) of the first ``LOGGED_COMPONENTS`` components after the step: where each coefficient
    #: sits in its box (0 = lower edge, 1 = upper edge), to watch for drift
    sigma_z: list[float] = field(default_factory=list)


#: how many leading components' σ(z) each step record carries
LOGGED_COMPONENTS = 5


def optimisation_step(session: RunSession, step: int) -> StepOutcome:
    """Render, score, backpropagate and (when every gradient is finite) apply one AdamW update."""
    state = session.state
    state.zero_grad()
    verts_world = session.prior_vertices(state.coefficients())
    views = session.objective.views(step, session.generators, verts_world.detach())
    conditions = views.conditions
    background = conditions.background_color if conditions.background_color is not None else state.background
    rendered = render_views(verts_world, session.prior.topology, views.cameras, session.renderer,
                            (views.resolution, views.resolution), albedo=state.field, background=background,
                            light=conditions.light, textureless=conditions.textureless,
                            cull_backfaces=session.cull_backfaces, frame=views.frame)
    result = session.objective.loss(rendered, views, step, session.generators)
    try:
        result.loss.backward()
    except torch.OutOfMemoryError as exc:  # the VAE/UNet backward is the usual peak
        raise RunError(
            "CUDA out of memory in the backward pass. To lower memory: diffusion.gradient_checkpointing=true "
            "(recomputes the VAE encoder), diffusion.dtype=fp16, or a smaller schedule.high_resolution") from exc
    loss = result.loss.detach()
    finite = state.step_if_finite(loss)
    sigma_z = torch.sigmoid(state.z.detach()[0, :LOGGED_COMPONENTS])
    return _outcome(loss, finite, result, views.resolution, sigma_z)


def _outcome(loss: torch.Tensor, finite: torch.Tensor, result, resolution: int,
             sigma_z: torch.Tensor | None = None) -> StepOutcome:
    """The step's log fields, read from the device in one transfer (the step's only sync).

    ``result.t`` [objects] and the gradient norms (0-dim) may be tensors (on any device) or, from
    an objective written before this contract, plain Python numbers, which need no transfer.
    """
    device = loss.device
    tensors, layout = [loss.reshape(1), finite.reshape(1).to(device)], []
    if sigma_z is not None:
        tensors.append(sigma_z.reshape(-1).to(device))
        layout.append(("sigma_z", sigma_z.numel()))
    for name in ("grad_norm_uncond", "grad_norm_cond", "t"):
        value = getattr(result, name)
        if isinstance(value, torch.Tensor):
            flat = value.detach().reshape(-1)
            tensors.append(flat.to(device))
            layout.append((name, flat.numel()))
    values = torch.cat([v.to(torch.float64) for v in tensors]).tolist()  # the one host sync
    fields, at = {}, 2
    for name, count in layout:
        fields[name], at = values[at:at + count], at + count
    t = fields.get("t", result.t)
    uncond = fields["grad_norm_uncond"][0] if "grad_norm_uncond" in fields else result.grad_norm_uncond
    cond = fields["grad_norm_cond"][0] if "grad_norm_cond" in fields else result.grad_norm_cond
    return StepOutcome(loss=values[0], t=[int(v) for v in t], grad_norm_uncond=uncond, grad_norm_cond=cond,
                       resolution=resolution, skipped=values[1] == 0.0, sigma_z=fields.get("sigma_z", []))
