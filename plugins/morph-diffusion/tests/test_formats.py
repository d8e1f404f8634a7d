"""The tiny models are real files: diffusers' own converters read them, round trips are exact."""

from __future__ import annotations

import json

import pytest
import torch
from diffusers import AutoencoderKL, UNet2DConditionModel
from diffusers.loaders.single_file_utils import convert_ldm_unet_checkpoint, convert_ldm_vae_checkpoint

from morph.testing.diffusion import predict_branches
from morph_diffusion.ldm_layout import unet_to_ldm, vae_to_ldm
from morph_diffusion.mvdream import MVDreamPrior
from morph_diffusion.mvdream_checkpoint import MVDREAM_UNET_CONFIG
from morph_diffusion.sd15 import SD15Prior
from morph_diffusion.tiny import SD21_TEXT_WIDTH, tiny_unet_config


def _assert_same_state(converted: dict, original: dict) -> None:
    assert set(converted) == set(original)
    for key, value in original.items():
        assert converted[key].shape == value.shape, key
        if value.device.type != "meta":
            assert torch.equal(converted[key], value), key


@pytest.mark.parametrize("config", [tiny_unet_config(32), tiny_unet_config(SD21_TEXT_WIDTH, camera=True),
                                    MVDREAM_UNET_CONFIG], ids=["tiny-sd15", "tiny-mvdream", "full-mvdream"])
def test_unet_ldm_layout_is_what_diffusers_reads(config) -> None:
    device = "meta" if config is MVDREAM_UNET_CONFIG else "cpu"  # full size: names and shapes only
    with torch.device(device):
        unet = UNet2DConditionModel.from_config(config)
    state = unet.state_dict()
    ldm = unet_to_ldm(state, unet.config)
    _assert_same_state(convert_ldm_unet_checkpoint({"model.diffusion_model." + k: v for k, v in ldm.items()},
                                                   unet.config), state)


@pytest.mark.parametrize("channels", [(32, 32, 32, 32), (128, 256, 512, 512)], ids=["tiny", "sd"])
def test_vae_ldm_layout_is_what_diffusers_reads(channels) -> None:
    with torch.device("meta" if channels[0] == 128 else "cpu"):
        vae = AutoencoderKL(block_out_channels=channels, down_block_types=("DownEncoderBlock2D",) * 4,
                            up_block_types=("UpDecoderBlock2D",) * 4, layers_per_block=2 if channels[0] == 128 else 1,
                            norm_num_groups=32)
    state = vae.state_dict()
    ldm = vae_to_ldm(state, vae.config)
    assert ldm["encoder.mid.attn_1.q.weight"].ndim == 4  # LDM's attention is a 1×1 convolution
    _assert_same_state(convert_ldm_vae_checkpoint({"first_stage_model." + k: v for k, v in ldm.items()},
                                                  vae.config), state)


def test_official_layout_checkpoint_loads_with_weights_only(tiny_models) -> None:
    state = torch.load(tiny_models.mvdream_checkpoint, map_location="cpu", weights_only=True)
    assert all(isinstance(v, torch.Tensor) for v in state.values())
    for key in ("model.diffusion_model.camera_embed.0.weight", "model.diffusion_model.camera_embed.2.bias",
                "model.diffusion_model.input_blocks.0.0.weight", "first_stage_model.encoder.conv_in.weight"):
        assert key in state, key
    assert state["model.diffusion_model.camera_embed.0.weight"].shape[1] == 16
    config = json.loads(tiny_models.mvdream_unet_config.read_text())
    assert config["class_embed_type"] == "projection" and config["sample_size"] == 8


def test_sd15_folder_save_load_round_trip(sd15_prior, noisy_latents, tmp_path) -> None:
    sd15_prior.pipeline.save_pretrained(tmp_path / "again")
    reloaded = SD15Prior(SD15Prior.Config(model=str(tmp_path / "again"), device="cpu"))
    for a, b in zip(predict_branches(sd15_prior, noisy_latents), predict_branches(reloaded, noisy_latents)):
        assert torch.equal(a, b)


def test_single_file_checkpoint_equals_the_folder(tiny_models, sd15_prior, noisy_latents) -> None:
    single = SD15Prior(SD15Prior.Config(model=str(tiny_models.sd15_single), config=str(tiny_models.sd15),
                                        device="cpu"))
    for a, b in zip(predict_branches(sd15_prior, noisy_latents), predict_branches(single, noisy_latents)):
        assert torch.equal(a, b)


def test_mvdream_converted_folder_round_trip(mvdream_prior, noisy_latents, tmp_path) -> None:
    mvdream_prior.save_pretrained(tmp_path / "converted")
    assert (tmp_path / "converted" / "unet" / "config.json").is_file()
    reloaded = MVDreamPrior(MVDreamPrior.Config(model=str(tmp_path / "converted"), device="cpu"))
    for a, b in zip(predict_branches(mvdream_prior, noisy_latents), predict_branches(reloaded, noisy_latents)):
        assert torch.equal(a, b), "multi-view attention was not re-attached after loading"


def test_manifest_lists_the_overrides(tiny_models) -> None:
    manifest = json.loads((tiny_models.root / "manifest.json").read_text())
    assert manifest == json.loads(json.dumps(tiny_models.overrides()))
    for overrides in manifest.values():
        for value in overrides.values():
            for path in value if isinstance(value, list) else [value]:
                if isinstance(path, str):
                    assert (tiny_models.root / path).exists()
