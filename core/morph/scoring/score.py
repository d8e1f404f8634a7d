"""Score run folders and other tools' mesh files against prompts: render turntables, ask a Metric.

Every target — a morph run folder or a mesh file (:mod:`morph.io.mesh_file`) — is rendered the same
way: the four turntable views (front, left, back, right) at ``size`` pixels, once with the
albedo ("color": albedo × shading) and once textureless ("shape": shading alone), through
:func:`morph.render.turntable_views`; then the metric scores both sets against the prompt.
The views are orthographic by default, as the thesis renders them (§5.3, Fig. 5.1/5.2);
``projection="perspective"`` gives the turntable's pinhole views (fov 30°, elevation 10°).
The metric and renderer are ordinary plugins (``mvclip`` and ``torch`` by default), so a third
party's metric scores the same renders.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch

from ..errors import ConfigError, MorphError, RunFolderError, UsageError
from ..types import MeshTopology

__all__ = ["ScoreTarget", "ScoringInput", "load_scoring_input", "render_color_and_shape",
           "score_targets", "score_pair", "check_size", "MIN_SIZE", "DEFAULT_PROJECTION"]

#: CLIP's input side; smaller renders would be upsampled and blur the comparison
MIN_SIZE = 224
#: the views metrics score by default: the thesis' orthographic front/left/back/right
DEFAULT_PROJECTION = "orthographic"


@dataclass(frozen=True)
class ScoreTarget:
    """One thing to score. ``prompt`` None: a run folder's own prompt (``run.prompt`` of its config)."""

    path: Path
    prompt: str | None = None
    method: str = ""


@dataclass(frozen=True, eq=False)
class ScoringInput:
    """A target ready to render: verts_world [N, 3] float32 (z-up), topology, textures tile -> uint8 [H, W, 3]."""

    kind: str  # "run" or "mesh"
    verts_world: torch.Tensor
    topology: MeshTopology
    textures: dict
    prompt: str | None
    albedo: str  # where the albedo came from, for the report


def _run_prompt(record) -> str | None:
    from ..config import recorded_value

    prompt = recorded_value(record.config, "run.prompt")
    return str(prompt) if prompt else None


def load_scoring_input(path: str | Path, up: str = "y") -> ScoringInput:
    """A run folder (its prior rebuilt from the registry, its baked textures) or a mesh file."""
    from ..run.folder import load_run, rebuild_prior

    path = Path(path)
    if path.is_dir():
        record = load_run(path)
        try:
            prior = rebuild_prior(record)
        except MorphError as exc:
            raise RunFolderError(f"cannot rebuild the prior of run {path}: {exc}. To score its exported mesh "
                             f"instead, pass {path / 'mesh.glb'}") from exc
        with torch.no_grad():
            device = prior.bounds[0].device
            verts_world = prior.vertices(record.coefficients[None].to(device))[0].detach().cpu()
        if not record.textures:
            raise RunFolderError(f"run {path} has no baked textures (textures/albedo.<UDIM>.png); it cannot be "
                             f"scored in colour")
        textures = {tile: np.array(image) for tile, image in record.textures.items()}  # writable copies for torch
        return ScoringInput("run", verts_world, prior.topology, textures, _run_prompt(record), "texture")
    from ..io.mesh_file import load_mesh_file

    mesh = load_mesh_file(path, up=up)
    return ScoringInput("mesh", mesh.verts_world, mesh.topology, mesh.textures, None,
                        "+".join(dict.fromkeys(mesh.albedo_sources)))


def render_color_and_shape(item: ScoringInput, renderer: Any, size: int = MIN_SIZE,
                           projection: str = DEFAULT_PROJECTION) -> tuple[torch.Tensor, torch.Tensor]:
    """(color, shape) turntables, each [4, 3, size, size] float in [0, 1] (front, left, back, right).

    color = albedo × shading, shape = shading alone; ``projection``: "orthographic" or "perspective".
    """
    from ..render.pipeline import TextureAlbedo
    from ..render.turntable import turntable_views

    albedo = TextureAlbedo.from_topology(item.topology, item.textures)
    return turntable_views(item.verts_world, item.topology, renderer, albedo, size, projection=projection)


def score_pair(metric: Any, color: torch.Tensor, shape: torch.Tensor, prompt: str) -> dict[str, float]:
    """{"color": …, "shape": …}: the metric's scores of one object's two view sets against ``prompt``."""
    helper = getattr(metric, "score_color_and_shape", None)
    if callable(helper):
        return {k: float(v) for k, v in helper(color, shape, prompt).items()}
    color_score, shape_score = metric.score_batch([color, shape], [prompt, prompt])
    return {"color": float(color_score), "shape": float(shape_score)}


def check_size(size: int) -> None:
    """Refuse render sides below CLIP's input (they would be upsampled and blur the comparison)."""
    if size < MIN_SIZE:
        raise ConfigError(f"render size {size} is below {MIN_SIZE} px, CLIP's input; use --size {MIN_SIZE} or more")


def score_targets(targets: Sequence[ScoreTarget], metric: Any, renderer: Any, size: int = MIN_SIZE,
                  up: str = "y", progress: Callable[[int, ScoreTarget], None] | None = None,
                  projection: str = DEFAULT_PROJECTION) -> list[dict]:
    """Score every target; one row per target: path, method, prompt, kind, albedo, color, shape."""
    check_size(size)
    rows = []
    for index, target in enumerate(targets):
        if progress is not None:
            progress(index, target)
        item = load_scoring_input(target.path, up=up)
        prompt = target.prompt if target.prompt is not None else item.prompt
        if not prompt:
            raise UsageError(f"no prompt for {target.path}: pass --prompt, or a --prompts file that names it "
                             f"(only run folders carry their own prompt)")
        color, shape = render_color_and_shape(item, renderer, size, projection)
        rows.append({"path": str(target.path), "method": target.method, "prompt": prompt, "kind": item.kind,
                     "albedo": item.albedo, **score_pair(metric, color, shape, prompt)})
    return rows
