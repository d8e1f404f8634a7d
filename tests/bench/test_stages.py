"""``morph bench run``'s stage breakdown is measured from outside the step and changes nothing."""

from __future__ import annotations

import inspect
import time

import torch

from morph.bench.stages import STAGES, Stopwatch, timed_step
from morph.run import step as step_module
from morph.run.step import optimisation_step


def test_the_timed_step_splits_a_step_into_its_stages(tiny_session):
    session = tiny_session()
    began = time.perf_counter()
    outcome, totals, seconds = timed_step(session, 0, Stopwatch())
    assert not outcome.skipped
    assert set(totals) == set(STAGES)
    assert all(value >= 0 for value in totals.values())
    assert sum(totals.values()) <= seconds <= time.perf_counter() - began  # exclusive: nothing counted twice


def test_timing_a_step_does_not_change_what_it_computes(tiny_session):
    plain, timed = tiny_session(), tiny_session()
    for step in range(3):  # 32² then 64²: the resolution switch included
        ours = optimisation_step(plain, step)
        theirs, _, _ = timed_step(timed, step)
        assert ours == theirs
    assert torch.equal(plain.state.z, timed.state.z)
    assert torch.equal(plain.state.field.encoding.table, timed.state.field.encoding.table)


def test_the_engine_step_carries_no_timing_code():
    source = inspect.getsource(step_module)
    assert "perf_counter" not in source and "Stopwatch" not in source
    assert list(inspect.signature(optimisation_step).parameters) == ["session", "step"]
