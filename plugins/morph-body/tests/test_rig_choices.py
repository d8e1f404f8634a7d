"""``geometry.rig`` is an enumerated setting: its choices are the sampler's rigs, checked while the config resolves."""

from __future__ import annotations

import pytest

from morph.run import resolve_config, section_config
from morph.errors import ConfigError
from morph_body.prior import BodyRig
from morph_body.sampler import RIGS


def test_the_choices_are_the_samplers_rigs():
    assert [str(rig) for rig in BodyRig] == list(RIGS)


def test_a_rig_resolves_and_a_wrong_one_names_the_choices():
    assert section_config(resolve_config(overrides=["geometry.rig=mixamo"]), "geometry").rig == "mixamo"
    with pytest.raises(ConfigError) as caught:
        resolve_config(overrides=["geometry.rig=unreal"])
    assert str(caught.value) == ("config key 'geometry.rig' in command-line overrides takes one of anny, default, "
                                 "game_engine, mixamo, cmu_mb; the value given is 'unreal'; use e.g. geometry.rig=anny")
