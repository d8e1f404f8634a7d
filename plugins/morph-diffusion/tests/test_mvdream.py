"""MVDream: views attend to each other, the camera matters, checkpoints are checked key by key."""

from __future__ import annotations

import pytest
import torch
from diffusers.models.attention_processor import Attention, AttnProcessor2_0

from morph.errors import CheckpointError, RunError
from morph.render.cameras import orbit_cameras
from morph.testing.diffusion import orbit_views, predict_branches
from morph_diffusion.multiview import MultiViewAttnProcessor
from morph_diffusion.mvdream import MVDreamPrior


def _mvdream(tiny_models, **changes) -> MVDreamPrior:
    return MVDreamPrior(MVDreamPrior.Config(**{**tiny_models.overrides()["mvdream"], "device": "cpu", **changes}))


def test_changing_one_view_changes_the_other_views(mvdream_prior, noisy_latents) -> None:
    _, cond = predict_branches(mvdream_prior, noisy_latents)
    changed = noisy_latents.clone()
    changed[2] += torch.randn_like(changed[2])
    _, cond_changed = predict_branches(mvdream_prior, changed)
    for view in (0, 1, 3):
        assert (cond_changed[view] - cond[view]).abs().max() > 1e-4, f"view {view} did not see view 2 change"


def test_objects_in_one_batch_do_not_see_each_other(mvdream_prior, noisy_latents) -> None:
    two_objects = torch.cat([noisy_latents, noisy_latents.flip(0)])
    both = orbit_cameras([0.0, 90.0, 180.0, 270.0] * 2, 15.0, 40.0, 2.0)
    _, cond_pair = predict_branches(mvdream_prior, two_objects, cameras=both)
    _, cond_alone = predict_branches(mvdream_prior, noisy_latents, cameras=orbit_views(4))
    assert torch.allclose(cond_pair[:4], cond_alone, atol=1e-5), "the second object leaked into the first"


def test_changing_the_camera_changes_the_output(mvdream_prior, noisy_latents) -> None:
    _, front = predict_branches(mvdream_prior, noisy_latents, cameras=orbit_views(4, 0.0))
    _, turned = predict_branches(mvdream_prior, noisy_latents, cameras=orbit_views(4, 30.0))
    assert (front - turned).abs().max() > 1e-4


def test_multiview_processor_is_attention_over_all_views_tokens() -> None:
    torch.manual_seed(0)
    attention = Attention(query_dim=32, heads=4, dim_head=8)
    tokens = torch.randn(8, 5, 32)  # 2 objects × 4 views, 5 tokens each
    joint = MultiViewAttnProcessor(4)(attention, tokens)
    expected = AttnProcessor2_0()(attention, tokens.reshape(2, 20, 32)).reshape(8, 5, 32)
    assert torch.allclose(joint, expected, atol=1e-6)


def test_every_self_attention_is_multi_view(mvdream_prior) -> None:
    processors = mvdream_prior.unet.attn_processors
    self_attention = [name for name in processors if name.endswith("attn1.processor")]
    assert self_attention and all(isinstance(processors[n], MultiViewAttnProcessor) for n in self_attention)
    assert not any(isinstance(p, MultiViewAttnProcessor) for n, p in processors.items() if "attn2" in n)


def test_missing_cameras_are_an_error(mvdream_prior, noisy_latents) -> None:
    embedding = mvdream_prior.encode_prompt("a chair")
    with pytest.raises(RunError, match="cameras"):
        mvdream_prior.predict_noise(noisy_latents, torch.full((4,), 500), embedding, None)


def _edited_checkpoint(tiny_models, tmp_path, edit):
    state = torch.load(tiny_models.mvdream_checkpoint, weights_only=True)
    edit(state)
    path = tmp_path / "sd-v2.1-base-4view.pt"
    torch.save(state, path)
    return str(path)


def test_a_missing_key_is_named(tiny_models, tmp_path) -> None:
    path = _edited_checkpoint(tiny_models, tmp_path,
                              lambda s: s.pop("model.diffusion_model.middle_block.1.proj_out.weight"))
    with pytest.raises(CheckpointError, match=r"missing keys.*mid_block\.attentions\.0\.proj_out\.weight"):
        _mvdream(tiny_models, model=path)


def test_an_unexpected_key_is_named(tiny_models, tmp_path) -> None:
    def add(state):
        state["model.diffusion_model.extra_head.weight"] = torch.zeros(3, 3)

    with pytest.raises(CheckpointError, match=r"unexpected keys model\.diffusion_model\.extra_head\.weight"):
        _mvdream(tiny_models, model=_edited_checkpoint(tiny_models, tmp_path, add))


def test_a_plain_stable_diffusion_checkpoint_is_not_mvdream(tiny_models) -> None:
    with pytest.raises(CheckpointError, match=r"camera_embed\.0\.weight.*not MVDream"):
        _mvdream(tiny_models, model=str(tiny_models.sd15_single))


def test_a_checkpoint_of_another_size_asks_for_its_unet_config(tiny_models) -> None:
    with pytest.raises(CheckpointError, match="diffusion.unet_config"):
        _mvdream(tiny_models, unet_config="")


def test_a_text_encoder_of_the_wrong_width_is_named(tiny_models) -> None:
    with pytest.raises(CheckpointError, match="diffusion.text_encoder"):
        _mvdream(tiny_models, text_encoder=str(tiny_models.sd15))
