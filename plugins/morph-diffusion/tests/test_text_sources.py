"""MVDream's text path without the removed stabilityai/stable-diffusion-2-1-base.

Each real source is a tiny model laid out like it (``text_layouts``): the official checkpoint's own
OpenCLIP tower, an sd2-community-style diffusers folder, a full conversion like
ashawkey/mvdream-sd2.1-diffusers, and a cached copy of the removed repository. Same weights, same
embeddings; the tokenizer pads as SD 2's does; the run's lock says which source served each part.
"""

from __future__ import annotations

import hashlib

import pytest
import torch

from morph_diffusion.mvdream import MVDreamPrior
from morph_diffusion.mvdream_sources import (CHECKPOINT_TOWER, MVDREAM_DIFFUSERS_REPO, REMOVED_SD21_REPO,
                                             SD2_COMMUNITY_REPO)

from . import text_layouts

PROMPT = "a cat"  # far fewer than 77 tokens: most of the sequence is padding


@pytest.fixture(scope="module")
def layouts(tmp_path_factory, tiny_models):
    root = tmp_path_factory.mktemp("text-sources")
    model, tokenizer = text_layouts.text_encoder()
    return {
        "model": model, "tokenizer": tokenizer,
        "official": text_layouts.official_checkpoint(tiny_models.mvdream_checkpoint, model, root / "official"),
        "sd2": text_layouts.sd2_folder(model, tokenizer, root / "sd2-community"),
        "full": text_layouts.mvdream_diffusers_folder(model, tokenizer, root / "mvdream-diffusers"),
    }


@pytest.fixture
def hub_cache(tmp_path, monkeypatch):
    """An empty Hugging Face cache and no Hub, as huggingface_hub reads them (HF_HUB_CACHE, HF_HUB_OFFLINE)."""
    from huggingface_hub import constants

    cache = tmp_path / "hf-cache"
    cache.mkdir()
    monkeypatch.setenv("HF_HUB_CACHE", str(cache))
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(cache))
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)
    return cache


def _prior(tiny_models, **settings) -> MVDreamPrior:
    values = dict(model=str(tiny_models.mvdream_checkpoint), unet_config=str(tiny_models.mvdream_unet_config),
                  device="cpu", dtype="fp32")
    values.update(settings)
    return MVDreamPrior(MVDreamPrior.Config(**values))


def _embedding(prior) -> torch.Tensor:
    return prior.encode_prompt(PROMPT).cond


def _reference(layouts) -> torch.Tensor:
    ids = layouts["tokenizer"](PROMPT, padding="max_length", max_length=77, return_tensors="pt").input_ids
    with torch.no_grad():
        return layouts["model"](ids).last_hidden_state


def test_the_official_checkpoints_tower_gives_sd2s_embeddings(layouts, tiny_models, hub_cache):
    text_layouts.put_in_hub_cache(hub_cache, SD2_COMMUNITY_REPO, layouts["sd2"])
    prior = _prior(tiny_models, model=str(layouts["official"]))
    torch.testing.assert_close(_embedding(prior), _reference(layouts), atol=1e-6, rtol=0)
    assert prior.weight_sources["text_encoder"]["source"] == CHECKPOINT_TOWER
    assert prior.weight_sources["tokenizer"]["source"] == SD2_COMMUNITY_REPO
    # nothing of the text encoder was read from a Hub repository: only the tokenizer's 4 files
    assert sorted(prior.weight_sources["tokenizer"]["files"]) == [
        "tokenizer/merges.txt", "tokenizer/special_tokens_map.json", "tokenizer/tokenizer_config.json",
        "tokenizer/vocab.json"]


@pytest.mark.parametrize("layout", ["sd2", "full"])
def test_a_text_encoder_folder_of_either_layout_gives_the_same_embeddings(layouts, tiny_models, hub_cache, layout):
    official = _embedding(_prior(tiny_models, model=str(layouts["official"]), text_encoder=str(layouts["sd2"])))
    prior = _prior(tiny_models, text_encoder=str(layouts[layout]))  # the tiny checkpoint has no tower
    torch.testing.assert_close(_embedding(prior), official, atol=1e-6, rtol=0)
    assert prior.weight_sources["text_encoder"]["source"] == f"folder {layouts[layout]}"


@pytest.mark.parametrize("repo", [SD2_COMMUNITY_REPO, MVDREAM_DIFFUSERS_REPO, REMOVED_SD21_REPO])
def test_each_fallback_repository_serves_from_the_cache(layouts, tiny_models, hub_cache, repo):
    """A checkpoint without a tower takes both text parts from the first cached repository of the
    stated order; a user's cached copy of the removed repository still works."""
    folder = layouts["full"] if repo == MVDREAM_DIFFUSERS_REPO else layouts["sd2"]
    text_layouts.put_in_hub_cache(hub_cache, repo, folder)
    prior = _prior(tiny_models)
    torch.testing.assert_close(_embedding(prior), _reference(layouts), atol=1e-6, rtol=0)
    assert prior.weight_sources["tokenizer"]["source"] == repo
    assert prior.weight_sources["text_encoder"]["source"] == repo


def test_the_earlier_source_wins_when_two_are_cached(layouts, tiny_models, hub_cache):
    text_layouts.put_in_hub_cache(hub_cache, REMOVED_SD21_REPO, layouts["sd2"])
    text_layouts.put_in_hub_cache(hub_cache, MVDREAM_DIFFUSERS_REPO, layouts["full"])
    assert _prior(tiny_models).weight_sources["tokenizer"]["source"] == MVDREAM_DIFFUSERS_REPO


def test_padding_is_sd2s_exclamation_mark_after_the_end_token(layouts, tiny_models, hub_cache):
    from transformers import CLIPTokenizer

    text_layouts.put_in_hub_cache(hub_cache, SD2_COMMUNITY_REPO, layouts["sd2"])
    tokenizer = _prior(tiny_models, model=str(layouts["official"])).tokenizer
    ids = tokenizer(PROMPT, padding="max_length", max_length=77).input_ids
    end = ids.index(tokenizer.eos_token_id)
    assert len(ids) == 77 and end < 20
    assert tokenizer.convert_ids_to_tokens(0) == "!"
    assert ids[end + 1:] == [0] * (76 - end)  # "!" (id 0), as SD 2 and OpenCLIP pad
    # CLIP's own tokenizer repeats <|endoftext|> instead: that is not what MVDream was trained on
    clip = CLIPTokenizer.from_pretrained(layouts["sd2"], subfolder="tokenizer", pad_token="<|endoftext|>")
    clip_ids = clip(PROMPT, padding="max_length", max_length=77).input_ids
    assert clip_ids[:end + 1] == ids[:end + 1] and clip_ids[end + 1:] == [clip.eos_token_id] * (76 - end)


def test_the_lock_records_each_parts_source_with_file_hashes(layouts, tiny_models, hub_cache):
    from morph.run.writer import diffusion_weight_sources, plugins_lock

    text_layouts.put_in_hub_cache(hub_cache, SD2_COMMUNITY_REPO, layouts["sd2"])
    prior = _prior(tiny_models, model=str(layouts["official"]))

    class Objective:
        diffusion = prior

    from omegaconf import OmegaConf

    lock = plugins_lock(OmegaConf.create({"diffusion": {"name": "mvdream"}}), diffusion_weight_sources(Objective()))
    weights = lock["plugins"]["diffusion"]["weights"]
    assert set(weights) == {"unet", "vae", "tokenizer", "text_encoder"}
    checkpoint = layouts["official"]
    assert weights["text_encoder"]["files"] == {checkpoint.name: hashlib.sha256(checkpoint.read_bytes()).hexdigest()}
    vocab = layouts["sd2"] / "tokenizer" / "vocab.json"
    assert weights["tokenizer"]["files"]["tokenizer/vocab.json"] == hashlib.sha256(vocab.read_bytes()).hexdigest()
    assert str(hub_cache) in weights["tokenizer"]["path"]


def test_a_run_writes_the_sources_into_plugins_lock_json(layouts, tiny_models, hub_cache, tmp_path, tiny_plugins):
    import json

    from morph.config import resolve_config
    from morph.run.engine import run

    from tests.run.conftest import TINY_RUN

    text_layouts.put_in_hub_cache(hub_cache, SD2_COMMUNITY_REPO, layouts["sd2"])
    overrides = [item for item in TINY_RUN if not item.startswith("diffusion.")] + [
        "diffusion.name=mvdream", f"diffusion.model={layouts['official']}",
        f"diffusion.unet_config={tiny_models.mvdream_unet_config}", "diffusion.dtype=fp32", "optim.iterations=2",
        "schedule.low_resolution_steps=1", f"run.output={tmp_path / 'run'}"]
    folder = run(resolve_config(overrides=overrides), progress=False)
    weights = json.loads((folder / "plugins.lock.json").read_text())["plugins"]["diffusion"]["weights"]
    assert weights["text_encoder"]["source"] == CHECKPOINT_TOWER
    assert weights["tokenizer"]["source"] == SD2_COMMUNITY_REPO
    assert weights["unet"]["files"] == weights["text_encoder"]["files"]  # one file: the official checkpoint
