"""The shipped Metric conformance suite, run on mvclip with the tiny exported CLIP."""

from __future__ import annotations

import pytest

from morph.testing import MetricTests
from morph_metrics.mvclip import MVCLIPMetric

pytestmark = pytest.mark.slow  # the session fixture exports a tiny CLIP (~10 s on 2 cores)


class TestMVCLIPConformance(MetricTests):
    plugin = MVCLIPMetric

    @pytest.fixture(scope="class")
    @classmethod
    def plugin_config(cls, exported_clip):
        return MVCLIPMetric.Config(model=str(exported_clip))
