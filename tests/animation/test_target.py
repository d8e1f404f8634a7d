"""animation_target: every field of the AnimationTarget filled from a rigged prior at one shape."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from morph.animation import animation_target
from morph.errors import ConfigError
from morph.testing.tiny_prior import TINY_JOINT_NAMES, TinyPrior


def test_target_of_the_tiny_prior_follows_the_shape():
    prior = TinyPrior()
    low, high = torch.zeros(prior.num_coefficients), torch.zeros(prior.num_coefficients)
    high[0] = float(prior.bounds[1][0])  # the height component at its upper edge
    rest, tall = animation_target(prior, low), animation_target(prior, high[None])
    assert rest.joint_names == TINY_JOINT_NAMES and rest.joint_parents == prior.topology.joint_parents
    np.testing.assert_allclose(rest.rest_heads, prior.joints(low[None])[0].double().numpy(), atol=1e-6)
    assert not np.allclose(rest.rest_heads, tall.rest_heads)
    assert rest.expression_names == prior.topology.expression_names
    assert rest.rig == "" and rest.rest_pose == "" and dict(rest.humanoid) == {}
    # no humanoid map: the first root joint stands in for the hips, the lowest vertex is the ground
    ground = float(prior.vertices(low[None])[0, :, 2].min())
    assert rest.leg_length == pytest.approx(float(rest.rest_heads[0, 2]) - ground, abs=1e-6)


def test_expression_names_can_be_the_exported_ones():
    target = animation_target(TinyPrior(), torch.zeros(4), expression_names=("a", "b"))
    assert target.expression_names == ("a", "b")


def test_an_unrigged_prior_is_refused():
    prior = TinyPrior()
    prior._joint_mean = None  # a prior file without a joint basis
    with pytest.raises(ConfigError, match="has no skeleton"):
        animation_target(prior, torch.zeros(4))
