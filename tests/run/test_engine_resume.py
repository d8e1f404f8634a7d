"""Long-run behaviour: Ctrl-C checkpoints, bit-identical resume, seeds, skipped non-finite steps."""

from __future__ import annotations

import contextlib
import signal

import numpy as np
import pytest
import torch

from morph.errors import ConfigError, RunError
from morph.hooks import get_plugin_manager, hookimpl
from morph.registry import register_plugin, unregister_plugin
from morph.run.checkpoint import CHECKPOINT_NAME, load_checkpoint
from morph.run.engine import run
from morph.run.folder import load_run
from morph.run.session import build_session
from morph.run.step import optimisation_step
from morph.run.steplog import read_log
from morph.testing.tiny_prior import TinyPrior


class StopAt:
    """A morph.hooks plugin that presses Ctrl-C (a real SIGINT) or raises ``error`` after a step."""

    def __init__(self, step: int, signal_it: bool = False, error: type[BaseException] = KeyboardInterrupt) -> None:
        self.step, self.signal_it, self.error = step, signal_it, error

    @hookimpl
    def morph_on_step(self, step, record):
        if step == self.step:
            if self.signal_it:
                signal.raise_signal(signal.SIGINT)
            else:
                raise self.error("stopped by the test")


@contextlib.contextmanager
def hook(plugin):
    manager = get_plugin_manager()
    manager.register(plugin)
    try:
        yield
    finally:
        manager.unregister(plugin)


def _result(folder):
    record = load_run(folder)
    field = torch.load(folder / "field.pt", weights_only=True)
    log = [{k: v for k, v in r.items() if k != "seconds"} for r in read_log(folder / "log.jsonl")]
    return record, field, log


def _assert_identical(a, b):
    (record_a, field_a, log_a), (record_b, field_b, log_b) = a, b
    assert torch.equal(record_a.z, record_b.z) and torch.equal(record_a.coefficients, record_b.coefficients)
    assert field_a.keys() == field_b.keys() and all(torch.equal(field_a[k], field_b[k]) for k in field_a)
    assert all(np.array_equal(record_a.textures[t], record_b.textures[t]) for t in record_a.textures)
    assert log_a == log_b


@pytest.mark.parametrize("signal_it", [True, False], ids=["sigint", "keyboard-interrupt"])
def test_resume_after_ctrl_c_matches_an_uninterrupted_run(tmp_path, tiny_config, signal_it):
    reference = _result(run(tiny_config(tmp_path / "straight"), progress=False))
    config = tiny_config(tmp_path / "stopped")
    with hook(StopAt(0, signal_it=signal_it)), pytest.raises(KeyboardInterrupt):
        run(config, progress=False)
    # SIGINT: the flag is read before the next step; KeyboardInterrupt: stops right after step 0
    assert load_checkpoint(tmp_path / "stopped").step == 1
    assert [r["step"] for r in read_log(tmp_path / "stopped" / "log.jsonl")] == [0]
    _assert_identical(_result(run(config, resume=True, progress=False)), reference)


def test_resume_after_a_crash_restarts_from_the_periodic_checkpoint(tmp_path, tiny_config):
    reference = _result(run(tiny_config(tmp_path / "straight"), progress=False))
    config = tiny_config(tmp_path / "crashed")
    with hook(StopAt(2, error=MemoryError)), pytest.raises(MemoryError):
        run(config, progress=False)
    # a crash is not Ctrl-C: the last periodic checkpoint (every 2 steps) is what is left
    assert load_checkpoint(tmp_path / "crashed").step == 2
    assert [r["step"] for r in read_log(tmp_path / "crashed" / "log.jsonl")] == [0, 1, 2]
    _assert_identical(_result(run(config, resume=True, progress=False)), reference)


def test_a_finished_run_kept_with_its_checkpoint_can_be_extended(tmp_path, tiny_config):
    reference = _result(run(tiny_config(tmp_path / "long"), progress=False))
    short = tiny_config(tmp_path / "short", "optim.iterations=2", "run.keep_checkpoint=true")
    run(short, progress=False)
    assert (tmp_path / "short" / CHECKPOINT_NAME).is_file()
    extended = run(tiny_config(tmp_path / "short", "run.keep_checkpoint=true"), resume=True, progress=False)
    _assert_identical(_result(extended), reference)


def test_resume_with_other_settings_is_refused(tmp_path, tiny_config):
    config = tiny_config(tmp_path / "run")
    with hook(StopAt(1)), pytest.raises(KeyboardInterrupt):
        run(config, progress=False)
    with pytest.raises(ConfigError, match=r"sds.cfg_scale: 10.0 -> 7.5.*morph run --resume -o"):
        run(tiny_config(tmp_path / "run", "sds.cfg_scale=7.5"), resume=True, progress=False)


def test_a_seed_makes_a_cpu_run_reproducible(tmp_path, tiny_config):
    first = _result(run(tiny_config(tmp_path / "a", "run.seed=7"), progress=False))
    second = _result(run(tiny_config(tmp_path / "b", "run.seed=7"), progress=False))
    _assert_identical(first, second)
    tables = [build_session(tiny_config(tmp_path / "c", f"run.seed={seed}")).state.field.encoding.table
              for seed in (7, 8)]
    assert not torch.equal(*tables)  # another seed, another run


class _PoisonGradient(torch.autograd.Function):
    """Identity forward; a NaN gradient backward (what an fp16 overflow in a real model produces)."""

    @staticmethod
    def forward(ctx, verts):
        return verts.view_as(verts)

    @staticmethod
    def backward(ctx, grad):
        return torch.full_like(grad, float("nan"))


class PoisonedPrior(TinyPrior):
    """The tiny prior, but the backward pass of chosen differentiable evaluations yields NaN."""

    name = "tiny-poisoned"
    poisoned_calls: set[int] = set()

    def __init__(self, config=None):
        super().__init__(config)
        self.calls = 0

    def vertices(self, coeffs):
        verts = super().vertices(coeffs)
        if not torch.is_grad_enabled():
            return verts
        self.calls += 1
        return _PoisonGradient.apply(verts) if self.calls - 1 in self.poisoned_calls else verts


@pytest.fixture
def poisoned(monkeypatch):
    register_plugin("geometry", PoisonedPrior)
    yield lambda calls: monkeypatch.setattr(PoisonedPrior, "poisoned_calls", set(calls))
    unregister_plugin("geometry", PoisonedPrior.name)


def test_a_non_finite_gradient_is_skipped_never_applied(tmp_path, tiny_config, poisoned):
    poisoned({1})
    session = build_session(tiny_config(tmp_path / "x", "geometry.name=tiny-poisoned"))
    optimisation_step(session, 0)
    z, table = session.state.z.detach().clone(), session.state.field.encoding.table.detach().clone()
    outcome = optimisation_step(session, 1)
    assert outcome.skipped
    assert torch.equal(session.state.z, z) and torch.equal(session.state.field.encoding.table, table)
    assert all(p.grad is None for p in session.state.parameters())
    assert not optimisation_step(session, 2).skipped and not torch.equal(session.state.z, z)


def test_a_non_finite_table_gradient_is_skipped_through_the_kernels_report(tmp_path, tiny_config, monkeypatch):
    # the hash grid's CPU backward reports its table gradient's finiteness, and RunState.finite
    # trusts it instead of summing the table: a NaN reaching only the table must still skip the step
    session = build_session(tiny_config(tmp_path / "x", "shading.textureless_probability=0"))
    optimisation_step(session, 0)
    encoding = session.state.field.encoding
    table = encoding.table.detach().clone()
    verdicts = []
    original = type(encoding).gradient_finiteness
    monkeypatch.setattr(type(encoding), "gradient_finiteness",
                        lambda self: verdicts.append(original(self)) or verdicts[-1])
    hook = encoding.register_forward_hook(lambda module, inputs, output: _PoisonGradient.apply(output))
    try:
        assert optimisation_step(session, 1).skipped
    finally:
        hook.remove()
    assert torch.equal(encoding.table, table)
    if encoding.active_backend(encoding.table) == "numba":
        assert {encoding.table: False} in verdicts  # the kernel's report said so
    assert not optimisation_step(session, 2).skipped and not torch.equal(encoding.table, table)


def test_skipped_steps_are_counted_in_the_log(tmp_path, tiny_config, poisoned):
    poisoned({1, 3})
    folder = run(tiny_config(tmp_path / "x", "geometry.name=tiny-poisoned"), progress=False)
    log = read_log(folder / "log.jsonl")
    assert [r["skipped"] for r in log] == [False, True, False, True]
    assert log[-1]["skipped_total"] == 2
    assert torch.isfinite(load_run(folder).z).all()


def test_a_run_whose_every_step_fails_stops_with_a_checkpoint(tmp_path, tiny_config, poisoned):
    poisoned(range(100))
    config = tiny_config(tmp_path / "x", "geometry.name=tiny-poisoned", "run.max_consecutive_skipped=3")
    with pytest.raises(RunError, match="last 3 steps"):
        run(config, progress=False)
    assert load_checkpoint(tmp_path / "x").skipped == 3
