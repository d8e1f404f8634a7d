"""morph's GeometricPriorTests on ``body`` with its default configuration."""

from __future__ import annotations

import pytest

from morph.testing import GeometricPriorTests
from morph_body.prior import BodyPrior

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
