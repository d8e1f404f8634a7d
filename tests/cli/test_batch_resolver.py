"""``morph batch``'s resolver: batch-wide options are each row's default, a row's own key wins."""

from __future__ import annotations

import pytest

from morph.errors import ConfigError
from morph_cli.options import batch_resolver


def _resolver(**options):
    return batch_resolver(None, [], "tiny", None, "fake", options=options)


def test_a_row_that_sets_the_seed_keeps_it_over_the_batch_wide_option(tiny_plugins):
    resolve = _resolver(seed=3)
    assert resolve([], {}).run.seed == 3
    assert resolve(["run.seed=5"], {}).run.seed == 5
    assert resolve([" run.seed = 7"], {}).run.seed == 7  # spaces around the key, as the config reads them
    assert resolve([], {"run.seed": 9}).run.seed == 9


def test_a_malformed_row_override_is_named_with_the_fix(tiny_plugins):
    with pytest.raises(ConfigError, match="'run.seed' is not KEY=VALUE"):
        _resolver(seed=3)(["run.seed"], {})
