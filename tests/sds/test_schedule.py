"""MVDream's timestep annealing: 980 at the start, U[20, 500] from step 8000, seeded draws."""

from __future__ import annotations

import pytest
import torch

from morph.errors import ConfigError
from morph.sds import SDSConfig, sample_timesteps, timestep_bounds, timestep_range


def test_range_anneals_linearly_from_098_to_002_050_and_stays() -> None:
    config = SDSConfig()
    assert timestep_range(0, config) == pytest.approx((0.98, 0.98))
    assert timestep_range(4000, config) == pytest.approx((0.50, 0.74))
    assert timestep_range(8000, config) == pytest.approx((0.02, 0.50))
    assert timestep_range(20000, config) == pytest.approx((0.02, 0.50))


def test_integer_bounds_are_980_at_the_start_and_20_500_at_the_end() -> None:
    config = SDSConfig()
    assert timestep_bounds(0, config, 1000) == (980, 980)
    assert timestep_bounds(8000, config, 1000) == (20, 500)


def test_one_timestep_per_batch_by_default() -> None:
    t = sample_timesteps(8000, SDSConfig(), 1000, 8, 4, torch.Generator().manual_seed(0))
    assert t.dtype == torch.int64 and t.shape == (8,)
    assert len(set(t.tolist())) == 1 and 20 <= int(t[0]) <= 500


def test_per_sample_timesteps_are_shared_within_an_object() -> None:
    config = SDSConfig(timestep_per_sample=True)
    t = sample_timesteps(8000, config, 1000, 64, 4, torch.Generator().manual_seed(1))
    objects = t.reshape(16, 4)
    assert (objects == objects[:, :1]).all(), "the views of one object got different timesteps"
    assert len(set(objects[:, 0].tolist())) > 4, "objects did not get their own timesteps"
    assert int(t.min()) >= 20 and int(t.max()) <= 500


def test_per_sample_single_view_draws_cover_the_range() -> None:
    config = SDSConfig(timestep_per_sample=True)
    t = sample_timesteps(8000, config, 1000, 4000, 1, torch.Generator().manual_seed(2))
    assert int(t.min()) == 20 and int(t.max()) == 500
    assert abs(float(t.float().mean()) - 260.0) < 8.0


def test_draws_follow_the_generator_seed() -> None:
    config = SDSConfig(timestep_per_sample=True)
    first = sample_timesteps(9000, config, 1000, 16, 1, torch.Generator().manual_seed(3))
    again = sample_timesteps(9000, config, 1000, 16, 1, torch.Generator().manual_seed(3))
    other = sample_timesteps(9000, config, 1000, 16, 1, torch.Generator().manual_seed(4))
    assert torch.equal(first, again) and not torch.equal(first, other)


def test_reversed_fractions_are_a_config_error() -> None:
    with pytest.raises(ConfigError, match="min_step"):
        timestep_range(8000, SDSConfig(min_step_end=0.6, max_step_end=0.5))


def test_a_batch_that_splits_an_object_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="camera.num_views"):
        sample_timesteps(0, SDSConfig(), 1000, 6, 4, torch.Generator())
