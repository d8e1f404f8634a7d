"""morph's GeometricPriorTests on ``body`` with its default configuration."""

from __future__ import annotations

import pytest

from morph.testing import GeometricPriorTests
from morph_body.prior import BodyPrior
from morph_body.testing import SMALL

pytestmark = pytest.mark.slow  # the session's first use samples 500 bodies through anny


class TestBodyPrior(GeometricPriorTests):
    plugin = BodyPrior
    config_overrides = {}

    @pytest.fixture(scope="class", autouse=True)
    @classmethod
    def _built_once(cls, body_prior, body_cache_dir):
        """The suite constructs its own instance: from the session's cached build."""
        with pytest.MonkeyPatch.context() as patch:
            patch.setenv("MORPH_CACHE_DIR", str(body_cache_dir))
            yield


class _SmallRig(GeometricPriorTests):
    """The suite on a quick build of one rig (the humanoid map check included)."""

    @pytest.fixture(scope="class", autouse=True)
    @classmethod
    def _built_once(cls, body_cache_dir):
        with pytest.MonkeyPatch.context() as patch:
            patch.setenv("MORPH_CACHE_DIR", str(body_cache_dir))
            yield


class TestBodyPriorGameEngine(_SmallRig):
    plugin = BodyPrior
    config_overrides = {"rig": "game_engine", **SMALL}


class TestBodyPriorCmu(_SmallRig):
    plugin = BodyPrior
    config_overrides = {"rig": "cmu_mb", **SMALL}


def test_a_broken_humanoid_map_fails_the_suite(rig_prior):
    prior = rig_prior("game_engine")
    broken = dict(prior.humanoid_bones, leftLowerLeg="thigh_r", leftElbow="lowerarm_l")
    del broken["head"]
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(type(prior), "humanoid_bones", property(lambda self: broken))
        with pytest.raises(AssertionError) as raised:
            GeometricPriorTests().test_humanoid_bones(prior)
    message = str(raised.value).splitlines()[0]
    assert "unknown humanoid bone 'leftElbow'" in message
    assert "required humanoid bone 'head' is not mapped" in message
    assert "humanoid bone 'leftLowerLeg' -> 'thigh_r' does not descend from 'leftUpperLeg' -> 'thigh_l'" in message
