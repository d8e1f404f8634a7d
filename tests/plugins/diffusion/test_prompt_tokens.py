"""The prompt a user steers (run.prompt_template, sds.negative_prompt, view directions) is the
prompt whose tokens reach the text encoder of a real (tiny) diffusers model."""

from __future__ import annotations

import pytest
import torch

from morph.config import create_plugin, resolve_config
from morph.errors import ConfigError
from morph.registry import register_plugin, unregister_plugin
from morph.render.cameras import orbit_cameras
from morph.run.session import build_session
from morph.testing.tiny_prior import TinyPrior


class TankTopPrior(TinyPrior):
    name = "tiny-tank-top"
    prompt_template = "{prompt}, shaved head, wearing a tank top"


@pytest.fixture
def tank_top_prior():
    register_plugin("geometry", TankTopPrior)
    yield
    unregister_plugin("geometry", TankTopPrior.name)


def _session(tiny_models, *overrides):
    """(session, token id rows the text encoder received) for an SDS run on tiny sd15."""
    received = []

    def factory(config, section):
        plugin = create_plugin(config, section)
        if section == "diffusion":
            plugin.text_encoder.register_forward_pre_hook(
                lambda module, args, kwargs: received.extend(args[0].tolist()), with_kwargs=True)
        return plugin

    config = resolve_config(overrides=["geometry.name=tiny-tank-top", "diffusion.name=sd15",
                                       f"diffusion.model={tiny_models.sd15}", "diffusion.device=cpu",
                                       "run.device=cpu", "run.prompt=a knight in plate armour",
                                       "appearance.log2_table_size=12", *overrides])
    return build_session(config, factory), received


def _ids(session, text):
    tokenizer = session.objective.diffusion.tokenizer
    return tokenizer(text, padding="max_length", max_length=tokenizer.model_max_length, truncation=True).input_ids


def test_the_prior_template_is_the_default_and_reaches_the_text_encoder(tiny_models, tank_top_prior):
    session, received = _session(tiny_models, "sds.view_dependent_prompting=false")
    templated = "a knight in plate armour, shaved head, wearing a tank top"
    negative = session.objective.sds_config.negative_prompt
    assert received == [_ids(session, templated), _ids(session, negative)]
    assert session.objective.conditioning.sent() == {"prompt_sent": templated, "negative_prompt_sent": negative}


@pytest.mark.parametrize("template, sent", [("{prompt}", "a knight in plate armour"),
                                            ("a photo of {prompt}, studio light",
                                             "a photo of a knight in plate armour, studio light")])
def test_run_prompt_template_replaces_the_prior_template(tiny_models, tank_top_prior, template, sent):
    session, received = _session(tiny_models, f"run.prompt_template='{template}'",
                                 "sds.negative_prompt='blurry, [low] quality'", "sds.view_dependent_prompting=false")
    assert received == [_ids(session, sent), _ids(session, "blurry, [low] quality")]


def test_a_template_without_the_prompt_is_refused(tiny_models, tank_top_prior):
    with pytest.raises(ConfigError, match="run.prompt_template.*no \\{prompt\\}"):
        _session(tiny_models, "run.prompt_template='a castle'")


def test_single_view_priors_get_each_view_direction_encoded_once(tiny_models, tank_top_prior):
    session, received = _session(tiny_models, "run.prompt_template='{prompt}'")
    base = "a knight in plate armour"
    texts = [base] + [f"{base}, {d} view" for d in ("side", "front", "back", "overhead")]
    negative = _ids(session, session.objective.sds_config.negative_prompt)
    assert received == [row for text in texts for row in (_ids(session, text), negative)]

    conditioning = session.objective.conditioning
    cameras = orbit_cameras([0.0, 90.0, 180.0, -100.0], [10.0, 10.0, 10.0, 70.0], 40.0, 2.0)
    embedding = conditioning.embedding_for(cameras)
    encoder = session.objective.diffusion
    expected = [encoder.encode_prompt(f"{base}, {d} view").cond[0] for d in ("front", "side", "back", "overhead")]
    assert torch.allclose(embedding.cond, torch.stack(expected))
    assert conditioning.sent()["view_prompts_sent"]["back"].endswith(", back view")
    received.clear()
    conditioning.embedding_for(cameras)
    assert received == []  # not re-encoded per step
