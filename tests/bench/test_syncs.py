"""A run step waits for the device at most once: counted on the CPU through the real code path."""

from __future__ import annotations

import pytest
import torch

from morph.bench.syncs import (HOST_SIDE, RENDER_LAYER, RENDER_LAYER_SYNCS, SyncCount, count_syncs, device_syncs,
                               kernel_sync_places)
from morph.errors import InvalidMeshError
from morph.kernels import registry
from morph.render import cameras
from morph.run.step import optimisation_step
from morph.testing.tiny_prior import TinyPrior


def test_the_counter_sees_conversions_and_data_dependent_shapes():
    x = torch.tensor([0.0, 2.0, 0.0, 3.0])
    with count_syncs() as syncs:
        float(x.sum())
        bool(x.any())
        x.tolist()
        torch.nonzero(x)
        x[x > 1]
        x * 2  # runs on the device without waiting
    assert [(e.kind, e.name) for e in syncs.events] == [
        ("conversion", "__float__"), ("conversion", "__bool__"), ("conversion", "tolist"),
        ("data-dependent", "nonzero"), ("data-dependent", "index[bool]")]
    assert syncs.events[0].where.startswith("test_syncs.py:")
    assert torch.Tensor.__float__ is not None and float(x.sum()) == 5.0  # the methods are restored


def _step_syncs(session, step: int):
    with count_syncs() as syncs:
        outcome = optimisation_step(session, step)
    # The views' draws come from the run's CPU generator (CPU tensors on every device) and the
    # render layer has its own (see RENDER_LAYER; reported by `morph bench run`): what is left is
    # the step's own: objective, SDS, backward, finiteness, optimiser, log record.
    return outcome, syncs.outside(*HOST_SIDE, *RENDER_LAYER)


def _torch_field(session, monkeypatch) -> None:
    # CUDA runs the field, the rasterizer and the silhouette search as torch ops (or a fused GPU
    # kernel): count that path, not numba's CPU kernels
    monkeypatch.setattr(registry, "_reference_only", True)  # as inside kernels.torch_formulations()


def test_a_step_synchronises_once(tiny_session, monkeypatch):
    session = tiny_session()
    _torch_field(session, monkeypatch)
    optimisation_step(session, 0)  # first-call set-up (lazy caches) is not the steady state
    outcome, own = _step_syncs(session, 3)
    assert [(e.name, e.where.split(":")[0]) for e in own] == [("tolist", "step.py")], own
    assert not outcome.skipped and outcome.grad_norm_cond > 0 and isinstance(outcome.loss, float)
    assert len(outcome.t) == 1 and 20 <= outcome.t[0] <= 980


def test_a_skipped_step_synchronises_once_and_changes_nothing(tiny_session, monkeypatch):
    session = tiny_session()
    _torch_field(session, monkeypatch)
    optimisation_step(session, 0)
    z, table = session.state.z.detach().clone(), session.state.field.encoding.table.detach().clone()
    moments = {k: v.clone() for k, v in session.state.optimizer.state[session.state.z].items()}
    objective = session.objective
    original = objective.loss

    def poisoned_loss(*args):
        result = original(*args)
        return type(result)(loss=result.loss * float("nan"), t=result.t,
                            grad_norm_uncond=result.grad_norm_uncond, grad_norm_cond=result.grad_norm_cond)
    monkeypatch.setattr(objective, "loss", poisoned_loss)
    outcome, own = _step_syncs(session, 1)
    assert outcome.skipped and len(own) == 1
    assert torch.equal(session.state.z, z) and torch.equal(session.state.field.encoding.table, table)
    after = session.state.optimizer.state[session.state.z]
    assert all(torch.equal(after[k], moments[k]) for k in moments)  # step count and moments untouched
    assert all(p.grad is None for p in session.state.parameters())


def _state_copy(session):
    return session.state.z.detach().clone(), session.state.field.encoding.table.detach().clone()


def test_the_render_layer_syncs_only_where_it_sizes_its_work(tiny_session, monkeypatch):
    # an accelerator's path: normalization reads nothing from the vertices (CPU tensors it checks)
    monkeypatch.setattr(cameras, "CHECKED_ON_HOST", ())
    session = tiny_session()
    _torch_field(session, monkeypatch)
    optimisation_step(session, 0)
    with count_syncs() as syncs:
        optimisation_step(session, 3)
    events = syncs.outside(*HOST_SIDE)
    rasterizer = SyncCount([e for e in events if "torch_raster.py" in e.functions])
    core = SyncCount([e for e in events if "torch_raster.py" not in e.functions])
    # exactly the documented table (RENDER_LAYER_SYNCS): a new sync in the render layer fails here
    assert core.by_function("render_views") == RENDER_LAYER_SYNCS, core.by_function("render_views")
    assert set(rasterizer.by_function()) <= kernel_sync_places("rasterize"), rasterizer.by_function()
    assert rasterizer.total >= 1  # the counter does see the plugin's rasterizer
    with count_syncs() as host_checked:
        monkeypatch.setattr(cameras, "CHECKED_ON_HOST", ("cpu",))
        optimisation_step(session, 4)
    assert host_checked.by_function("normalization") == {"check_normalizable __bool__": 2}
    # what `morph bench run` reports as waiting for a GPU: the CPU path's vertex checks are not
    on_device = device_syncs(host_checked)["by_function"]
    assert {k: v for k, v in on_device.items() if k in RENDER_LAYER_SYNCS} == RENDER_LAYER_SYNCS
    assert on_device["_outcome tolist"] == 1 and not any("check_normalizable" in k for k in on_device)


@pytest.mark.parametrize("broken", ["nan", "inf", "coinciding"])
def test_broken_vertices_on_the_device_path_skip_the_step(tiny_session, monkeypatch, broken):
    monkeypatch.setattr(cameras, "CHECKED_ON_HOST", ())  # no check: nothing but the step's flag stops them
    session = tiny_session()
    optimisation_step(session, 0)
    z, table = _state_copy(session)
    original = session.prior_vertices

    def broken_vertices(coefficients):
        verts = original(coefficients)
        if broken in ("nan", "inf"):
            return torch.cat([verts[:1] * float(broken), verts[1:]])
        return verts * 0 + verts.mean(0)

    monkeypatch.setattr(session, "prior_vertices", broken_vertices)
    outcome = optimisation_step(session, 1)
    assert outcome.skipped
    assert torch.equal(session.state.z, z) and torch.equal(session.state.field.encoding.table, table)


def test_a_prior_with_unusable_vertices_fails_when_the_session_is_built(tiny_session, monkeypatch):
    original = TinyPrior.vertices
    monkeypatch.setattr(TinyPrior, "vertices", lambda self, c: original(self, c) * 0)
    with pytest.raises(InvalidMeshError, match="zero extent"):
        tiny_session()
