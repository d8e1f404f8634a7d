"""The shipped FakeDiffusionPrior passes the conformance suite it is meant to stand in for."""

from __future__ import annotations

from morph.testing import DiffusionPriorTests
from morph.testing.fakes import FakeDiffusionPrior


class TestFakeSingleView(DiffusionPriorTests):
    plugin = FakeDiffusionPrior
    config_overrides = {"device": "cpu"}


class TestFakeMultiView(DiffusionPriorTests):
    plugin = FakeDiffusionPrior
    config_overrides = {"device": "cpu", "num_views": 4}


class TestFakeVPrediction(DiffusionPriorTests):
    plugin = FakeDiffusionPrior
    config_overrides = {"device": "cpu", "prediction_type": "v_prediction", "resolution": 32}
