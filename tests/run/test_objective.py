"""The ``Objective`` seam: both objectives (and the bench's timed proxy) have exactly its members.

``isinstance`` against a ``runtime_checkable`` protocol only asks whether the names exist, so a
method that lost a parameter or gained one still passes it; these tests compare signatures too,
and check that the step calls nothing on an objective beyond what the protocol states.
"""

from __future__ import annotations

import inspect
import typing

import pytest
import torch

from morph.bench.stages import Stopwatch, timed_session
from morph.run.objective import Objective
from morph.run.reconstruction import ReconstructionObjective, write_reference
from morph.run.sds_objective import SDSObjective
from morph.run.session import build_session
from morph.run.step import optimisation_step
from morph.render.cameras import orbit_cameras
from morph.testing.tiny_prior import TinyPrior
from morph_renderers.torch_raster import TorchRenderer


def protocol_members(protocol: type) -> tuple[set[str], dict[str, inspect.Signature]]:
    """(data members, {method: signature without ``self``}) that ``protocol`` declares itself."""
    data = set(protocol.__dict__.get("__annotations__", {}))
    data |= {name for name, value in vars(protocol).items() if isinstance(value, property)}
    methods = {name: inspect.signature(value) for name, value in vars(protocol).items()
               if inspect.isfunction(value) and not name.startswith("_")}
    return data, {name: sig.replace(parameters=list(sig.parameters.values())[1:]) for name, sig in methods.items()}


def mismatches(candidate: object, protocol: type) -> list[str]:
    """What ``candidate`` (an instance, or a class) lacks or declares differently; empty when it conforms.

    Methods must take the protocol's parameters by the same names, kinds and defaults (the step
    passes some by keyword), and where an implementation annotates a parameter or its return,
    the annotation must resolve to the protocol's.
    """
    data, methods = protocol_members(protocol)
    problems = [f"no attribute {name!r}" for name in sorted(data) if not hasattr(candidate, name)]
    for name, expected in sorted(methods.items()):
        method = getattr(candidate, name, None)
        if not callable(method):
            problems.append(f"no method {name!r}")
            continue
        actual = inspect.signature(method)
        if isinstance(candidate, type):  # an unbound function: drop ``self``
            actual = actual.replace(parameters=list(actual.parameters.values())[1:])
        shape = [(p.name, p.kind, p.default) for p in actual.parameters.values()]
        if shape != [(p.name, p.kind, p.default) for p in expected.parameters.values()]:
            problems.append(f"{name}{actual} differs from the protocol's {name}{expected}")
            continue
        wanted = typing.get_type_hints(getattr(protocol, name))
        for key, hint in typing.get_type_hints(method).items():
            if hint != wanted[key]:
                problems.append(f"{name}: {key} is {hint} where the protocol has {wanted[key]}")
    return problems


def test_the_protocol_states_what_the_engine_calls():
    data, methods = protocol_members(Objective)
    assert data == {"uses_background_field"}
    assert {name: list(sig.parameters) for name, sig in methods.items()} == {
        "views": ["step", "generators", "verts_world"], "loss": ["rendered", "views", "step", "generators"]}


@pytest.mark.parametrize("objective", [SDSObjective, ReconstructionObjective])
def test_both_objective_classes_have_the_protocols_members(objective):
    assert mismatches(objective, Objective) == []
    assert isinstance(objective.uses_background_field, bool)
    # annotated as the protocol is: every parameter and the return
    assert set(typing.get_type_hints(objective.loss)) == {"rendered", "views", "step", "generators", "return"}


class _RenamedViews:
    uses_background_field = True

    def view(self, step, generators, verts_world): ...

    def loss(self, rendered, views, step, generators): ...


class _LossWithoutGenerators:
    uses_background_field = False

    def views(self, step, generators, verts_world): ...

    def loss(self, rendered, views, step): ...


class _NoBackgroundAnswer:
    def views(self, step, generators, verts_world): ...

    def loss(self, rendered, views, step, generators): ...


class _LossOfATensor:
    uses_background_field = True

    def views(self, step, generators, verts_world): ...

    def loss(self, rendered: torch.Tensor, views, step, generators): ...


def test_a_renamed_method_a_lost_parameter_a_wrong_type_or_a_missing_attribute_fails():
    rendered = typing.get_type_hints(Objective.loss)["rendered"]  # RenderedViews, wherever it lives
    assert mismatches(_LossOfATensor, Objective) == [
        f"loss: rendered is <class 'torch.Tensor'> where the protocol has {rendered}"]
    assert mismatches(_RenamedViews, Objective) == ["no method 'views'"]
    assert mismatches(_LossWithoutGenerators(), Objective) == [
        "loss(rendered, views, step) differs from the protocol's "
        "loss(rendered: 'RenderedViews', views: 'StepViews', step: 'int', generators: 'RunGenerators') -> 'StepLoss'"]
    assert mismatches(_NoBackgroundAnswer, Objective) == ["no attribute 'uses_background_field'"]
    # why signatures are compared: the runtime check sees names only
    assert isinstance(_LossWithoutGenerators(), Objective)


@pytest.fixture
def sds_session(tiny_config, tmp_path):
    return build_session(tiny_config(tmp_path / "sds"))


@pytest.fixture
def reconstruction_session(tiny_config, tmp_path):
    reference = write_reference(tmp_path / "reference", TinyPrior(), torch.tensor([1.0, -0.5, 0.5, -1.0]),
                                orbit_cameras([0.0, 180.0], 20.0, 40.0, 1.6), TorchRenderer(), 32)
    return build_session(tiny_config(tmp_path / "fit", "run.objective=reconstruction", f"run.reference={reference}"))


@pytest.mark.parametrize("which", ["sds_session", "reconstruction_session"])
def test_a_built_session_holds_a_conforming_objective(which, request):
    session = request.getfixturevalue(which)
    expected = SDSObjective if which == "sds_session" else ReconstructionObjective
    assert type(session.objective) is expected
    assert isinstance(session.objective, Objective) and mismatches(session.objective, Objective) == []
    # the background field exists exactly when the objective asks for it
    assert (session.state.background is not None) == session.objective.uses_background_field


def test_the_benchs_timed_proxy_is_an_objective(sds_session):
    timed = timed_session(sds_session, Stopwatch(synchronize=False)).objective
    assert mismatches(timed, Objective) == []
    assert timed.uses_background_field is sds_session.objective.uses_background_field


class _Recording:
    """Forwards to an objective and records which of its attributes the step asks for."""

    def __init__(self, inner) -> None:
        self._inner, self.asked = inner, []

    def __getattr__(self, name: str):
        self.asked.append(name)
        return getattr(self._inner, name)


@pytest.mark.parametrize("which", ["sds_session", "reconstruction_session"])
def test_a_step_calls_nothing_on_the_objective_beyond_the_protocol(which, request):
    session = request.getfixturevalue(which)
    recording = _Recording(session.objective)
    session.objective = recording
    outcome = optimisation_step(session, 0)
    assert recording.asked == ["views", "loss"]
    assert not outcome.skipped and outcome.loss > 0
