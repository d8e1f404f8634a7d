"""One optimisation step, and a stopwatch that splits its time into stages (for ``morph bench run``).

    z ─σ_AABB─► coeffs ─prior─► verts ─render_views (albedo field, shading, background)─► rgb
      ─objective (SDS or reconstruction)─► loss ─backward─► finite? ─AdamW─► z, fields

A step whose loss or any gradient entry is non-finite is *skipped*: the gradients are dropped
and the optimiser does not move, so nothing non-finite ever reaches the state or the outputs.
Stages timed: ``prior``, ``render`` (rasterize, barycentrics, shading, antialias; without the
field), ``field`` (albedo and background field evaluations inside the render), ``objective``
(the diffusion model's VAE and UNet for SDS), ``objective_backward`` (backward from the loss
to the renders: the VAE encoder and the resize), ``backward`` (the rest: renders to z and the
fields) and ``optimizer`` (finiteness check and AdamW).
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass
from typing import Callable, Iterator

import torch

from ..errors import RunError
from ..render.views import render_views
from .session import RunSession

__all__ = ["Stopwatch", "StepOutcome", "optimisation_step"]


class Stopwatch:
    """Exclusive wall time per named stage; nested stages are subtracted from their parent.

    ``enabled=False`` makes every stage free (the engine's normal mode); ``synchronize`` waits for
    CUDA at stage boundaries so GPU time lands in the right stage.
    """

    def __init__(self, enabled: bool = True, synchronize: bool = False) -> None:
        self.enabled, self.synchronize = enabled, synchronize
        self.totals: dict[str, float] = {}
        self._stack: list[list] = []

    def _sync(self) -> None:
        if self.synchronize and torch.cuda.is_available():
            torch.cuda.synchronize()

    @contextlib.contextmanager
    def stage(self, name: str) -> Iterator[None]:
        if not self.enabled:
            yield
            return
        self._sync()
        frame = [name, time.perf_counter(), 0.0]  # name, start, time spent in nested stages
        self._stack.append(frame)
        try:
            yield
        finally:
            self._sync()
            self._stack.pop()
            elapsed = time.perf_counter() - frame[1]
            self.totals[name] = self.totals.get(name, 0.0) + elapsed - frame[2]
            if self._stack:
                self._stack[-1][2] += elapsed

    def charge(self, name: str, seconds: float) -> None:
        """Move ``seconds`` of the current stage to stage ``name`` (for times measured inside it)."""
        if not self.enabled:
            return
        self.totals[name] = self.totals.get(name, 0.0) + seconds
        if self._stack:
            self._stack[-1][2] += seconds

    def timed(self, name: str, fn: Callable) -> Callable:
        """``fn`` wrapped so that each call is timed as stage ``name``."""
        if not self.enabled:
            return fn

        def wrapper(*args, **kwargs):
            with self.stage(name):
                return fn(*args, **kwargs)
        return wrapper

    def reset(self) -> None:
        self.totals.clear()


@dataclass
class StepOutcome:
    """What one step did: the log fields, and whether its update was applied."""

    loss: float
    t: list[int]
    grad_norm_uncond: float | None
    grad_norm_cond: float | None
    resolution: int
    skipped: bool


_NO_STOPWATCH = Stopwatch(enabled=False)


def optimisation_step(session: RunSession, step: int, stopwatch: Stopwatch = _NO_STOPWATCH) -> StepOutcome:
    """Render, score, backpropagate and (when every gradient is finite) apply one AdamW update."""
    state = session.state
    state.zero_grad()
    with stopwatch.stage("prior"):
        verts_world = session.prior_vertices(state.coefficients())
    views = session.objective.views(step, session.generators, verts_world.detach())
    conditions = views.conditions
    if conditions.background_color is not None:
        background = conditions.background_color
    else:
        background = stopwatch.timed("field", state.background)
    with stopwatch.stage("render"):
        rendered = render_views(verts_world, session.prior.topology, views.cameras, session.renderer,
                                (views.resolution, views.resolution), albedo=stopwatch.timed("field", state.field),
                                background=background, light=conditions.light, textureless=conditions.textureless,
                                cull_backfaces=session.cull_backfaces)
    with stopwatch.stage("objective"):
        result = session.objective.loss(rendered, views, step, session.generators)
    with stopwatch.stage("backward"):
        if stopwatch.enabled and rendered.rgb.requires_grad:
            began = time.perf_counter()
            rendered.rgb.register_hook(lambda grad: stopwatch.charge("objective_backward",
                                                                     time.perf_counter() - began))
        try:
            result.loss.backward()
        except torch.OutOfMemoryError as exc:  # the VAE/UNet backward is the usual peak
            raise RunError(
                "CUDA out of memory in the backward pass. To lower memory: diffusion.gradient_checkpointing=true "
                "(recomputes the VAE encoder), diffusion.dtype=fp16, or a smaller schedule.high_resolution") from exc
    with stopwatch.stage("optimizer"):
        finite = bool(torch.isfinite(result.loss.detach())) and state.gradients_finite()
        if finite:
            state.step()
        else:
            state.zero_grad()
    return StepOutcome(loss=float(result.loss.detach()), t=result.t, grad_norm_uncond=result.grad_norm_uncond,
                       grad_norm_cond=result.grad_norm_cond, resolution=views.resolution, skipped=not finite)
