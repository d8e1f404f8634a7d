"""Conformance suite for ``Metric`` plugins.

    from morph.testing import MetricTests

    class TestMyMetric(MetricTests):
        plugin = MyMetric
        config_overrides = {"model": "/path/to/weights"}

Checks what the core and ``morph score`` rely on: class attributes and an omegaconf-compatible
``Config``; ``score(views [V, 3, H, W] float in [0, 1] torch tensor, prompt)`` returns a finite
float that is deterministic, depends on both the views and the prompt, accepts 1 or 4 views at
several resolutions and tensors that require grad, and leaves its input untouched;
``score_batch`` agrees with ``score`` and rejects mismatched lengths with a ``MorphError``.

A subclass whose config needs a value known only at test time (a model exported into a tmp
folder) overrides the ``plugin_config`` fixture. When the plugin's weights are missing
(``WeightsNotFoundError``) the suite is skipped with that message.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import pytest
import torch

from ..errors import MorphError
from ..protocols import Metric
from .contract import PluginContractTests

__all__ = ["MetricTests", "smooth_views"]


def smooth_views(seed: int, num_views: int = 4, size: tuple[int, int] = (64, 64)) -> torch.Tensor:
    """[V, 3, H, W] float32 in [0, 1]: seeded low-frequency colour images (render-like, not noise)."""
    generator = torch.Generator().manual_seed(seed)
    coarse = torch.rand(num_views, 3, 4, 4, generator=generator)
    return torch.nn.functional.interpolate(coarse, size=size, mode="bilinear", align_corners=False).clamp(0, 1)


class MetricTests(PluginContractTests):
    """Base class: set ``plugin`` (and ``config_overrides``) in a subclass."""

    plugin: ClassVar[type]
    config_overrides: ClassVar[dict[str, Any]] = {}
    prompts: ClassVar[tuple[str, str]] = ("a red apple on a table", "an old sea captain with a grey beard")
    #: relative tolerance between score_batch and score (batched kernels may differ in the last digits)
    batch_rtol: ClassVar[float] = 1e-4

    @pytest.fixture(scope="class")
    @classmethod
    def metric(cls, plugin_config) -> Any:
        return cls.construct(plugin_config)

    def test_is_a_metric(self, metric) -> None:
        assert isinstance(metric, Metric)

    def test_score_is_a_finite_float(self, metric) -> None:
        score = metric.score(smooth_views(0), self.prompts[0])
        assert isinstance(score, float), f"score returned {type(score).__name__}, expected float"
        assert math.isfinite(score)

    def test_score_is_deterministic(self, metric) -> None:
        views = smooth_views(1)
        assert metric.score(views, self.prompts[0]) == pytest.approx(metric.score(views.clone(), self.prompts[0]),
                                                                     rel=1e-6, abs=1e-6)

    def test_score_depends_on_views_and_prompt(self, metric) -> None:
        a, b = smooth_views(2), smooth_views(3)
        assert metric.score(a, self.prompts[0]) != metric.score(b, self.prompts[0]), "score ignores the views"
        assert metric.score(a, self.prompts[0]) != metric.score(a, self.prompts[1]), "score ignores the prompt"

    @pytest.mark.parametrize("num_views, size", [(1, (64, 64)), (4, (96, 96)), (4, (80, 120))])
    def test_score_accepts_view_counts_and_resolutions(self, metric, num_views, size) -> None:
        assert math.isfinite(metric.score(smooth_views(4, num_views, size), self.prompts[0]))

    def test_score_accepts_tensors_that_require_grad(self, metric) -> None:
        views = smooth_views(5)
        expected = metric.score(views, self.prompts[0])
        assert metric.score(views.clone().requires_grad_(True), self.prompts[0]) == pytest.approx(expected, rel=1e-6)

    def test_score_leaves_views_untouched(self, metric) -> None:
        views = smooth_views(6)
        before = views.clone()
        metric.score(views, self.prompts[0])
        assert torch.equal(views, before)

    def test_empty_views_are_rejected(self, metric) -> None:
        with pytest.raises(MorphError):
            metric.score(torch.zeros(0, 3, 64, 64), self.prompts[0])

    def test_score_batch_matches_score(self, metric) -> None:
        views = [smooth_views(7), smooth_views(8, 2)]
        batch = metric.score_batch(views, list(self.prompts))
        assert len(batch) == 2 and all(isinstance(s, float) for s in batch)
        singles = [metric.score(v, p) for v, p in zip(views, self.prompts)]
        assert batch == pytest.approx(singles, rel=self.batch_rtol, abs=self.batch_rtol)

    def test_score_batch_rejects_mismatched_lengths(self, metric) -> None:
        with pytest.raises(MorphError):
            metric.score_batch([smooth_views(9)], list(self.prompts))
