"""The thesis' text-to-3D objective (``run.objective=sds``), an :class:`~morph.run.objective.Objective`.

An objective gives the views of each step (``views(step, generators, verts_world) -> StepViews``)
and the loss of their renders (``loss(rendered, views, step, generators) -> StepLoss``); the
protocol and both data types live in :mod:`morph.run.objective` (re-exported here).

:class:`SDSObjective`: random views (thesis §5.1) at the scheduled resolution, scored by a
frozen diffusion prior through :func:`morph.sds.score_distillation`. A one-view prior gets the
V views as a batch of V independent images (no cameras); a multi-view prior gets them as
groups with their cameras.
The image-reconstruction objective lives in :mod:`morph.run.reconstruction`.
"""

from __future__ import annotations

import torch

from ..errors import ConfigError
from ..render.cameras import sample_cameras
from ..render.shading import sample_view_conditions
from ..render.pipeline import RenderedViews
from ..sds.distillation import score_distillation
from .objective import StepLoss, StepViews
from .prompts import PromptConditioning, templated_prompt
from .randomness import RunGenerators

__all__ = ["StepViews", "StepLoss", "SDSObjective", "scheduled_resolution", "templated_prompt"]


def scheduled_resolution(step: int, schedule) -> int:
    """Render side at ``step``: ``low_resolution`` for the first ``low_resolution_steps`` steps, then high."""
    return int(schedule.low_resolution if step < schedule.low_resolution_steps else schedule.high_resolution)


class SDSObjective:
    """Score distillation against ``diffusion`` (a DiffusionPrior) for ``prompt`` (already templated).

    Args:
        config: the resolved run config (sections ``sds``, ``camera``, ``shading``, ``schedule``).
        device: where cameras and lights live (the run's device).
    """

    uses_background_field = True

    def __init__(self, diffusion, prompt: str, config, device: torch.device) -> None:
        from .resolve import section_config

        self.diffusion = diffusion
        self.prompt = prompt
        self.device = device
        self.camera_config = section_config(config, "camera")
        self.shading_config = section_config(config, "shading")
        self.sds_config = section_config(config, "sds")
        self.schedule = section_config(config, "schedule")
        views = self.camera_config.num_views
        if views % int(diffusion.num_views):
            raise ConfigError(f"camera.num_views={views} is not a whole number of {diffusion.num_views}-view "
                              f"groups for diffusion prior {type(diffusion).__name__}; "
                              f"set camera.num_views={diffusion.num_views}")
        # every text (and, for single-view priors, each view direction's) is encoded once, here
        self.conditioning = PromptConditioning(diffusion, prompt, self.sds_config.negative_prompt, self.sds_config)
        self.embedding = self.conditioning.embedding

    def views(self, step: int, generators: RunGenerators, verts_world: torch.Tensor) -> StepViews:
        cameras = sample_cameras(self.camera_config, generators.views, self.device)
        conditions = sample_view_conditions(self.shading_config, cameras, generators.views,
                                            self.camera_config.object_radius)
        return StepViews(cameras=cameras, resolution=scheduled_resolution(step, self.schedule),
                         conditions=conditions)

    def loss(self, rendered: RenderedViews, views: StepViews, step: int, generators: RunGenerators) -> StepLoss:
        cameras = views.cameras if int(self.diffusion.num_views) > 1 else None
        embedding = self.conditioning.embedding_for(views.cameras)
        result = score_distillation(self.diffusion, rendered.rgb, embedding, cameras, step,
                                    self.sds_config, generators.noise)
        per_object = result.t.reshape(-1, int(self.diffusion.num_views))[:, 0]
        return StepLoss(loss=result.loss, t=per_object,
                        grad_norm_uncond=result.grad_norm_uncond, grad_norm_cond=result.grad_norm_cond)
