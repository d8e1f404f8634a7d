"""Conformance suites that plugin authors import into their own tests.

    from morph.testing import GeometricPriorTests

    class TestMyPrior(GeometricPriorTests):
        plugin = MyPrior
        config_overrides = {"path": "..."}

Each base class checks the protocol contract a user depends on; capabilities a plugin lacks
are skipped. ``morph check-plugin KIND:NAME`` runs the suite on an installed plugin.
"""

from __future__ import annotations

import pytest

from ..lazy import attach

_SUITES = {
    "GeometricPriorTests": "morph.testing.geometry",
    "RendererTests": "morph.testing.renderer",
    "DiffusionPriorTests": "morph.testing.diffusion",
    "MetricTests": "morph.testing.metric",
}
# Register the suites (not this package, which is already imported) so their asserts are rewritten.
pytest.register_assert_rewrite(*_SUITES.values())

SUITE_FOR_KIND = {"geometry": "GeometricPriorTests", "renderer": "RendererTests",
                  "diffusion": "DiffusionPriorTests", "metric": "MetricTests"}

#: shipped fakes and fixtures for plugin authors' tests (real, tiny implementations; no weights)
_HELPERS = {
    "FakeDiffusionPrior": "morph.testing.fakes",
    "TinyPrior": "morph.testing.tiny_prior",
    "make_tiny_linear_model": "morph.testing.tiny_prior",
    "assert_valid_gltf": "morph.testing.validators",
}

__getattr__, __dir__, __all__ = attach(__name__, {**_SUITES, **_HELPERS}, eager=("SUITE_FOR_KIND",))
