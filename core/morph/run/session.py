"""Everything a run needs, built from a resolved config: device, plugins, objective, state, generators.

Construction order matters for reproducibility: global random state is seeded first, the plugins
are loaded (which may or may not draw from it), then it is seeded again before the fields are
initialised and before the first step, so a seed fixes the fields and the whole run whatever the
plugins do while loading.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, Callable

import torch
from omegaconf import DictConfig

from ..animation.rest_pose import check_rest_pose
from ..allocator import keep_freed_memory
from ..config import create_plugin
from ..devices import resolve_device
from ..errors import ConfigError
from ..protocols import GeometricPrior, Renderer
from ..render.cameras import check_normalizable
from ..render.config import FieldConfig
from ..render.field import AlbedoField, BackgroundField
from ..render.part_field import PartAlbedoField
from .config import ObjectiveName, OptimConfig, RunConfig
from .objective import Objective
from .sds_objective import SDSObjective, templated_prompt
from .randomness import RunGenerators, seed_everything
from .resolve import section_config
from .state import RunState

__all__ = ["RunSession", "resolve_device", "build_session", "OBJECTIVES"]

OBJECTIVES = tuple(ObjectiveName)


@dataclass
class RunSession:
    """A run ready to step.

    ``prior``, ``renderer``: the loaded geometry and renderer plugins (``prior`` moved to the run's
    device where it has ``to``). ``objective``: an ``SDSObjective`` or a ``ReconstructionObjective``
    (``run.objective``), which the step calls only through the :class:`~morph.run.objective.Objective`
    protocol. ``run`` and ``optim``: the typed sections (``morph.run.section_config``), read at
    the point of use (``session.run.preview_every`` is an int) instead of casting ``config.run`` values.
    """

    config: DictConfig
    device: torch.device
    prior: GeometricPrior
    renderer: Renderer
    objective: Objective
    state: RunState
    generators: RunGenerators
    cull_backfaces: bool
    run: RunConfig
    optim: OptimConfig

    def prior_vertices(self, coefficients: torch.Tensor) -> torch.Tensor:
        """[1, K] coefficients -> [N, 3] world vertices on the run's device."""
        prior_device = self.prior.bounds[0].device
        return self.prior.vertices(coefficients.to(prior_device))[0].to(self.device)


def _plugin_config(config: DictConfig, device: torch.device) -> DictConfig:
    """The config handed to plugins: an unset diffusion device follows ``run.device``."""
    config = copy.deepcopy(config)
    diffusion = config.get("diffusion")
    if diffusion is not None and "device" in diffusion and diffusion.device in ("", "auto"):
        diffusion.device = str(device)
    return config


PluginFactory = Callable[[DictConfig, str], Any]


def _build_objective(config: DictConfig, plugin_config: DictConfig, prior: GeometricPrior, device: torch.device,
                     plugin_factory: PluginFactory) -> Objective:
    run = section_config(config, "run")
    if run.objective == "sds":
        if not run.prompt.strip():
            raise ConfigError("run.prompt is empty; say what to make with --prompt 'an old sea captain'")
        diffusion = plugin_factory(plugin_config, "diffusion")
        if run.prompt_template:
            prompt = templated_prompt(run.prompt_template, run.prompt, key="run.prompt_template")
        else:
            prompt = templated_prompt(getattr(prior, "prompt_template", "{prompt}"), run.prompt)
        return SDSObjective(diffusion, prompt, config, device)
    if run.objective == "reconstruction":
        from .reconstruction import ReconstructionObjective, load_reference

        if not run.reference.strip():
            raise ConfigError("run.objective=reconstruction needs run.reference=FOLDER (views + cameras.json)")
        return ReconstructionObjective(load_reference(run.reference), config, device)
    raise ConfigError(f"run.objective={run.objective!r} is not one of {', '.join(OBJECTIVES)}")


def _locate_weights(config: DictConfig) -> None:
    """Call the diffusion plugin's optional ``locate_weights(config)`` (cheap: finds files, reads none)."""
    from ..config import plugin_config
    from ..registry import get_plugin_class

    if section_config(config, "run").objective != "sds" or "diffusion" not in config:
        return
    locate = getattr(get_plugin_class("diffusion", config.diffusion.name), "locate_weights", None)
    if callable(locate):
        locate(plugin_config(config, "diffusion"))


def albedo_field_for(prior: GeometricPrior, config: FieldConfig) -> torch.nn.Module:
    """The run's albedo field: one :class:`AlbedoField`, or one per part of a dressed prior (its ``wear``) under
    ``appearance.per_part`` (:mod:`morph.render.part_field`); the body's field is built first, so it starts
    as a bare run's."""
    wear = tuple(getattr(prior, "wear", ()) or ())
    if not (config.per_part and wear):
        return AlbedoField(config)
    return PartAlbedoField((prior.inner.name, *wear), config)


def build_session(config: DictConfig, plugin_factory: PluginFactory | None = None) -> RunSession:
    """Load the plugins and build the initial state of a run (z at the mean shape, fresh fields).

    ``plugin_factory(config, section)`` builds each plugin (default :func:`morph.config.create_plugin`);
    a batch worker passes a cache so that weights load once for all the rows it runs.
    """
    plugin_factory = plugin_factory or create_plugin
    keep_freed_memory()  # a step's tensors are not faulted in again every step (morph.allocator)
    run = section_config(config, "run")
    device = resolve_device(run.device)
    seed = run.seed
    seed_everything(seed)
    plugin_config = _plugin_config(config, device)
    holds = getattr(plugin_factory, "holds", None)  # a batch worker's cache: loaded weights need no search
    if not (callable(holds) and holds(plugin_config, "diffusion")):
        _locate_weights(plugin_config)  # a missing model fails now, not after the prior was built
    prior = plugin_factory(plugin_config, "geometry")
    from .wear import dress_for_run

    prior = dress_for_run(prior, config, run.prompt)  # geometry.wear: the layers join the mesh before it moves
    if callable(getattr(prior, "to", None)):
        prior = prior.to(device) or prior
    if "export" in config:  # export.rest_pose=T on a prior without arms fails now, not after the optimisation
        check_rest_pose(section_config(config, "export").rest_pose, prior)
        from ..layers.lod import check_lods

        check_lods(list(section_config(config, "export").lods), prior)  # a bad name fails now, not at the end
    renderer = plugin_factory(plugin_config, "renderer")
    objective = _build_objective(config, plugin_config, prior, device, plugin_factory)
    seed_everything(seed)
    field_config: FieldConfig = section_config(config, "appearance")
    albedo = albedo_field_for(prior, field_config)
    background = BackgroundField(field_config) if objective.uses_background_field else None
    optim = section_config(config, "optim")
    state = RunState(prior.bounds, albedo, background, optim, device)
    seed_everything(seed)
    session = RunSession(config=config, device=device, prior=prior, renderer=renderer, objective=objective,
                         state=state, generators=RunGenerators.from_seed(seed, device),
                         cull_backfaces=section_config(config, "shading").cull_backfaces, run=run, optim=optim)
    # The steps do not check the vertices on an accelerator (a host sync each: see
    # cameras.CHECKED_ON_HOST): a prior that gives NaN or coinciding vertices fails here, clearly.
    with torch.no_grad():
        check_normalizable(session.prior_vertices(state.coefficients()))
    return session
