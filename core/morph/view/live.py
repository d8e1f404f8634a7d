"""``morph run --view``: the optimisation watched live in the browser.

:class:`LiveView` is an observer for :func:`morph.run.engine.run` (``observers=[live]``): it is
called after every step with the session, the number of steps done and the step's log record.
Every step it only appends loss and t to the history (cheap); every ``run.view_every`` steps
(and after the last) it sends the current shape, its skeleton, a ``run.view_texture_resolution``
bake of the current albedo field, and the loss/t plots. The bake dominates the cost of a
refresh, which is why it is small and infrequent (the overhead is measured in the README).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from ..render.bake import bake_textures
from ..run.folder import prior_joints
from .scene import MeshScene, frame_camera

__all__ = ["LiveView", "run_with_view"]


class LiveView:
    """Observer ``(session, step, record)`` showing a run on ``server``; ``every`` overrides ``run.view_every``."""

    def __init__(self, server: Any, every: int | None = None, texture_resolution: int | None = None):
        self.server, self._every, self._resolution = server, every, texture_resolution
        self._total: int | None = None
        self.steps: list[int] = []
        self.losses: list[float] = []
        self.ts: list[float] = []
        self.refreshes = 0
        self.scene: MeshScene | None = None
        self.status = server.gui.add_markdown("Waiting for the first step…")
        self.plot = None

    def __call__(self, session: Any, step: int, record: dict) -> None:
        self.steps.append(int(record["step"]))
        loss, t = record.get("loss"), record.get("t")
        self.losses.append(float(loss) if loss is not None and not record.get("skipped") else math.nan)
        self.ts.append(float(np.mean(t)) if t is not None else math.nan)
        if self._total is None:
            self._total = session.optim.iterations
            if self._every is None:
                self._every = session.run.view_every
        every, total = self._every, self._total
        if step == 1 or step >= total or (every > 0 and step % every == 0):
            self.refresh(session, step, total)

    @torch.no_grad()
    def refresh(self, session: Any, step: int, total: int) -> None:
        """Send the current shape, albedo bake and plots."""
        state, topology = session.state, session.prior.topology
        coefficients = state.coefficients()
        verts_world = session.prior_vertices(coefficients)
        resolution = self._resolution or session.run.view_texture_resolution
        textures = bake_textures(topology, verts_world, state.field, resolution, session.renderer)
        joints = prior_joints(session.prior, coefficients[0].to(session.prior.bounds[0].device))
        first = self.scene is None
        if first:
            self.scene = MeshScene(self.server, topology)
        self.scene.set_textures(textures)
        self.scene.update(verts_world.cpu(), None if joints is None else joints.cpu())
        if first:
            frame_camera(self.server, self.scene.verts_world)
        self._plot()
        loss = next((v for v in reversed(self.losses) if not math.isnan(v)), math.nan)
        self.status.content = f"step **{step}/{total}** · loss {loss:.4g} · t {self.ts[-1]:.0f}"
        self.refreshes += 1

    def _plot(self) -> None:
        data = tuple(np.asarray(v, np.float64) for v in (self.steps, self.losses, self.ts))
        if len(self.steps) < 2:
            return
        if self.plot is None:
            self.plot = self.server.gui.add_uplot(data, ({"label": "step"}, {"label": "loss", "stroke": "red"},
                                                         {"label": "t", "stroke": "blue"}),
                                                  mode=2, title="loss and t", aspect=1.6)
        else:
            self.plot.data = data

    def close(self) -> None:
        """Remove the live panel and scene (the finished run's viewer takes their place)."""
        for handle in (self.status, self.plot):
            if handle is not None:
                handle.remove()
        if self.scene is not None:
            self.scene.remove()


def run_with_view(config: Any, resume: bool = False, overwrite: bool = False, host: str = "127.0.0.1",
                  port: int = 8080, announce: Callable[[str], None] = print, keep_serving: bool = True) -> Path:
    """``morph run --view``: the run with a :class:`LiveView`; then its folder in a ``RunView`` until Ctrl-C.

    Ctrl-C during the optimisation stops the run as without ``--view`` (checkpoint, exit 130)
    and closes the server; ``keep_serving=False`` returns as soon as the run is written.
    """
    from ..owned_folder import check_output_path
    from ..run.engine import run
    from ..run.folder import output_folder
    from .run_view import RunView
    from .server import serve_until_interrupted, server_url, start_server

    check_output_path(output_folder(config), "output folder")  # a bad -o fails before a server starts
    server = start_server(host, port, label="morph run")
    try:
        announce(f"live view: {server_url(server)}")
        live = LiveView(server)
        folder = run(config, resume=resume, overwrite=overwrite, observers=[live])
        if not keep_serving:
            server.stop()
            return folder
        live.close()
        RunView(server, folder)
        announce(f"run written to {folder}; still showing it at {server_url(server)} (Ctrl-C to stop)")
    except BaseException:
        server.stop()
        raise
    serve_until_interrupted(server)
    return folder
