"""The seam between the engine and what a run optimises against: the ``Objective`` protocol.

The step (:func:`morph.run.step.optimisation_step`) knows nothing of diffusion or reference
images; it calls an objective twice per step::

    verts_world ─objective.views─► StepViews ─render_views─► RenderedViews ─objective.loss─► StepLoss

and :func:`morph.run.session.build_session` reads ``uses_background_field`` once, to decide
whether the run owns a background field. That is all the engine, the step, the session and
``morph bench run`` (whose timed proxy, ``morph.bench.stages._TimedObjective``, wraps one) call
on an objective; checkpoints hold no objective state (an objective is rebuilt from the config,
its randomness is drawn from the run's generators). The two implementations are
:class:`morph.run.sds_objective.SDSObjective` (thesis §5.1) and
:class:`morph.run.reconstruction.ReconstructionObjective`; ``run.objective`` picks one.

One optional extra is read where present, not declared here: a text-driven objective's
``conditioning`` (:class:`morph.run.prompts.PromptConditioning`), which the engine prints and
records in ``run.json`` (``prompt_sent``, …); an objective without it sends no text.

The protocol lives here, in the run layer, and not in :mod:`morph.protocols` beside the plugin
protocols: an objective is no plugin (no entry point, no ``Config``; the session builds it),
and its signature names run-layer data (``StepViews``, ``StepLoss``, ``RunGenerators``), which
the bottom-layer ``protocols`` module, importing only ``morph.types``, must not.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import torch

from ..render.shading import ViewConditions
from ..render.pipeline import RenderedViews
from ..types import Cameras
from .randomness import RunGenerators

__all__ = ["Objective", "StepViews", "StepLoss"]


@dataclass(frozen=True, eq=False)
class StepViews:
    """What one step renders.

    Attributes:
        cameras: V cameras in normalised object coordinates of the shape being rendered.
        resolution: render side in pixels (square renders).
        conditions: light, textureless coin and background colour (None: the background field).
        frame: None when the cameras live in the rendered shape's own normalised frame (renders
            invariant to its size and position: SDS), or the fixed (center [3], scale []) they live
            in (world-anchored cameras: reconstruction); see ``render_views``.
    """

    cameras: Cameras
    resolution: int
    conditions: ViewConditions
    frame: tuple[torch.Tensor, torch.Tensor] | None = None


@dataclass(frozen=True, eq=False)
class StepLoss:
    """loss: scalar tensor to minimise; t: timestep per object ([objects] int64 tensor, or an
    empty list when not diffusion-based); grad_norm_uncond / grad_norm_cond: the two SDS gradient
    parts (0-dim tensors; None otherwise). Tensors stay on the device: the step reads every
    logged number in one transfer (plain Python numbers are accepted too)."""

    loss: torch.Tensor
    t: torch.Tensor | list[int]
    grad_norm_uncond: torch.Tensor | float | None = None
    grad_norm_cond: torch.Tensor | float | None = None


@runtime_checkable
class Objective(Protocol):
    """What a run optimises against: the views of each step, and the loss of their renders.

    * ``uses_background_field``: whether the run learns a background field (SDS: True, the
      diffusion prior sees the object over it) or the objective brings its own background
      colour in ``StepViews.conditions`` (reconstruction: False). Read once, when the session
      is built.
    * ``views(step, generators, verts_world)``: ``step`` is the 0-based index of the step about
      to run (it selects the scheduled resolution); ``generators`` are the run's own
      (``generators.views``, on the CPU, is the only source of view randomness, so a seed fixes
      the views on every device); ``verts_world`` is [N, 3] float32, world frame (metres, z-up,
      facing −y), detached: the shape about to be rendered. Returns the step's ``StepViews``.
    * ``loss(rendered, views, step, generators)``: ``rendered`` is ``render_views``' output for
      those views (``rgb`` [V, 3, R, R] float32 in [0, 1], ``alpha`` [V, 1, R, R], differentiable
      w.r.t. the vertices and the fields), ``views`` the object ``views`` returned this step;
      noise is drawn from ``generators.noise`` (on the run's device). Returns a ``StepLoss``
      whose ``loss`` is a 0-dim float32 tensor the step backpropagates; nothing in it may be
      read on the host (the step makes the one transfer).
    """

    @property
    def uses_background_field(self) -> bool: ...  # read only: a class attribute satisfies it

    def views(self, step: int, generators: RunGenerators, verts_world: torch.Tensor) -> StepViews: ...

    def loss(self, rendered: RenderedViews, views: StepViews, step: int, generators: RunGenerators) -> StepLoss: ...
