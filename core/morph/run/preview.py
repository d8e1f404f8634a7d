"""Contact sheets of a run in progress: ``preview/step_NNNNNN.png`` every ``run.preview_every`` steps.

Each sheet is the turntable (front, left, back, right; albedo·shading above, shading alone
below) of the current shape and field, from fixed cameras and lights, so successive sheets
compare pixel by pixel. Drawing one draws no random numbers, so previews never change a run.
"""

from __future__ import annotations

from pathlib import Path

import torch

from ..atomic import atomic_path
from ..render.turntable import turntable_sheet
from .session import RunSession

__all__ = ["PREVIEW_FOLDER", "preview_path", "write_preview"]

PREVIEW_FOLDER = "preview"


def preview_path(folder: str | Path, step: int) -> Path:
    """``<folder>/preview/step_<step>.png``, ``step`` = number of steps done."""
    return Path(folder) / PREVIEW_FOLDER / f"step_{step:06d}.png"


@torch.no_grad()
def write_preview(session: RunSession, folder: str | Path, step: int, size: int) -> Path:
    """Render and write the sheet for the state after ``step`` steps; returns its path."""
    verts_world = session.prior_vertices(session.state.coefficients())
    sheet = turntable_sheet(verts_world, session.prior.topology, session.renderer, albedo=session.state.field,
                            size=size)
    path = preview_path(folder, step)
    with atomic_path(path) as tmp:
        sheet.save(tmp, format="PNG")
    return path
