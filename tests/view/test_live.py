"""``morph run --view``: the engine's step observers and the live view they drive."""

from __future__ import annotations

import numpy as np
import pytest

from morph.registry import register_plugin, unregister_plugin
from morph.testing.fakes import FakeDiffusionPrior
from tests.run.conftest import TINY_RUN


@pytest.fixture
def tiny_config(tiny_prior, tmp_path):
    from morph.run import resolve_config

    register_plugin("diffusion", FakeDiffusionPrior)
    yield lambda *overrides: resolve_config(overrides=[*TINY_RUN, f"run.output={tmp_path / 'run'}", *overrides])
    unregister_plugin("diffusion", FakeDiffusionPrior.name)


@pytest.mark.slow
def test_observers_see_every_step_with_its_log_record(tiny_config):
    from morph.run.engine import run

    seen = []
    run(tiny_config(), progress=False, observers=[lambda session, step, record: seen.append((step, record["step"]))])
    assert seen == [(1, 0), (2, 1), (3, 2), (4, 3)]


def test_the_live_view_shows_the_current_shape_albedo_and_loss(server, tiny_config, tiny_prior):
    from morph.run.engine import run
    from morph.run.folder import load_run
    from morph.view.live import LiveView

    live = LiveView(server, every=2)
    folder = run(tiny_config("run.view_texture_resolution=16"), progress=False, observers=[live])
    assert live.refreshes == 3  # after step 1 (something to look at at once), steps 2 and 4
    assert live.steps == [0, 1, 2, 3] and np.isfinite(live.losses).all()
    plotted = live.plot.data
    assert [len(series) for series in plotted] == [4, 4, 4]
    final = tiny_prior.vertices(load_run(folder).coefficients[None])[0].numpy()
    np.testing.assert_allclose(live.scene.served_vertices, final, atol=1e-5)  # the last refresh is the result
    assert live.scene.glb_bytes and "step **4/4**" in live.status.content


def test_run_with_view_serves_while_running_and_returns_the_folder(tiny_config):
    from morph.view.live import run_with_view

    from .conftest import free_port

    lines = []
    folder = run_with_view(tiny_config(), port=free_port(), announce=lines.append, keep_serving=False)
    assert (folder / "run.json").is_file()
    assert lines and lines[0].startswith("live view: http://127.0.0.1:")
