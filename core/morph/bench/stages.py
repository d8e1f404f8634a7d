"""A run step split into stages, timed from outside the step (``morph bench run``).

:func:`timed_step` runs the engine's own :func:`morph.run.step.optimisation_step` on a copy of
the session whose components are timed proxies, so the step itself carries no timing code:

* ``prior``: ``prior.vertices`` (the proxy prior);
* ``render``: from the prior's return to the objective's call: the view draws, rasterize,
  barycentrics, shading, antialias — without the field calls inside it;
* ``field``: every albedo and background field evaluation (the proxy state's fields);
* ``objective``: ``objective.loss`` forward (resize, VAE encoder, UNet for SDS);
* ``objective_backward``: backward from the loss to the renders (VAE encoder, resize), up to
  the gradient reaching ``rendered.rgb`` (a tensor hook);
* ``backward``: the rest of the backward pass (renders to z and the fields);
* ``optimizer``: finiteness flag and the masked AdamW update (the proxy state's
  ``step_if_finite``).

With ``synchronize`` (the default where CUDA is available) the stopwatch waits for the GPU at
each stage boundary, so GPU time lands in its stage (and the step is slower than a real one).
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from typing import Callable, Iterator, cast

import torch

from ..protocols import GeometricPrior
from ..render.pipeline import RenderedViews
from ..run.objective import StepLoss, StepViews
from ..run.randomness import RunGenerators
from ..run.session import RunSession
from ..run.state import RunState

__all__ = ["Stopwatch", "STAGES", "timed_session", "timed_step"]

STAGES = ("prior", "render", "field", "objective", "objective_backward", "backward", "optimizer")


class Stopwatch:
    """Exclusive wall time per named stage; nested stages are subtracted from their parent.

    Stages are opened and closed as a stack, either with ``stage(name)`` (a context) or with
    ``start(name)`` / ``stop(name)`` across calls; ``synchronize`` waits for CUDA at every
    boundary so GPU time lands in the right stage.
    """

    def __init__(self, synchronize: bool | None = None) -> None:
        self.synchronize = torch.cuda.is_available() if synchronize is None else synchronize
        self.totals: dict[str, float] = {}
        self._stack: list[list] = []  # [name, start, seconds spent in nested stages]

    def _now(self) -> float:
        if self.synchronize and torch.cuda.is_available():
            torch.cuda.synchronize()
        return time.perf_counter()

    def start(self, name: str) -> None:
        self._stack.append([name, self._now(), 0.0])

    def stop(self, name: str) -> None:
        if not self._stack or self._stack[-1][0] != name:
            open_stages = [frame[0] for frame in self._stack]
            raise RuntimeError(f"stopwatch: stage {name!r} is not the innermost open stage ({open_stages})")
        frame = self._stack.pop()
        elapsed = self._now() - frame[1]
        self.totals[name] = self.totals.get(name, 0.0) + elapsed - frame[2]
        if self._stack:
            self._stack[-1][2] += elapsed

    @contextlib.contextmanager
    def stage(self, name: str) -> Iterator[None]:
        self.start(name)
        try:
            yield
        finally:
            self.stop(name)

    def split(self, name: str) -> None:
        """Move the innermost open stage's time so far to stage ``name``; it goes on from now."""
        frame = self._stack[-1]
        now = self._now()
        self.totals[name] = self.totals.get(name, 0.0) + now - frame[1] - frame[2]
        frame[1], frame[2] = now, 0.0

    def timed(self, name: str, fn: Callable) -> Callable:
        """``fn`` wrapped so that each call is timed as stage ``name``."""
        def wrapper(*args, **kwargs):
            with self.stage(name):
                return fn(*args, **kwargs)
        return wrapper


class _Proxy:
    """Forwards every attribute to the wrapped component except those the subclass defines."""

    def __init__(self, inner, watch: Stopwatch) -> None:
        self._inner, self._watch = inner, watch

    def __getattr__(self, name: str):
        return getattr(self._inner, name)


class _TimedPrior(_Proxy):
    def vertices(self, coefficients: torch.Tensor) -> torch.Tensor:
        with self._watch.stage("prior"):
            verts = self._inner.vertices(coefficients)
        self._watch.start("render")  # until the objective is called: views, rasterize, shading
        return verts


class _TimedObjective(_Proxy):
    """An :class:`~morph.run.objective.Objective` itself: ``views`` and ``uses_background_field``
    pass through (their time stays in ``render``), ``loss`` is timed."""

    @property
    def uses_background_field(self) -> bool:
        return self._inner.uses_background_field

    def views(self, step: int, generators: RunGenerators, verts_world: torch.Tensor) -> StepViews:
        return self._inner.views(step, generators, verts_world)

    def loss(self, rendered: RenderedViews, views: StepViews, step: int, generators: RunGenerators) -> StepLoss:
        self._watch.stop("render")
        with self._watch.stage("objective"):
            result = self._inner.loss(rendered, views, step, generators)
        self._watch.start("backward")
        if rendered.rgb.requires_grad:  # the gradient reaching the renders ends the objective's backward
            rendered.rgb.register_hook(lambda grad: self._watch.split("objective_backward"))
        return result


class _TimedState(_Proxy):
    @property
    def field(self):
        return self._watch.timed("field", self._inner.field)

    @property
    def background(self):
        background = self._inner.background
        return None if background is None else self._watch.timed("field", background)

    def step_if_finite(self, loss: torch.Tensor) -> torch.Tensor:
        self._watch.stop("backward")
        with self._watch.stage("optimizer"):
            return self._inner.step_if_finite(loss)


def timed_session(session: RunSession, watch: Stopwatch) -> RunSession:
    """A copy of ``session`` (sharing its state, plugins and generators) with timed components."""
    # the prior and state proxies forward every other attribute (``_Proxy``): they stand in for the real ones
    return dataclasses.replace(session, prior=cast(GeometricPrior, _TimedPrior(session.prior, watch)),
                               objective=_TimedObjective(session.objective, watch),
                               state=cast(RunState, _TimedState(session.state, watch)))


def timed_step(session, step: int, watch: Stopwatch | None = None):
    """Run one real step of ``session`` timed by stage: (StepOutcome, {stage: seconds}, total seconds)."""
    from ..run.step import optimisation_step

    watch = watch or Stopwatch()
    began = watch._now()
    outcome = optimisation_step(timed_session(session, watch), step)
    total = watch._now() - began
    return outcome, dict(watch.totals), total
