"""LoRAs change the output, compose with weights, fuse, unfuse bit for bit, and fail loudly."""

from __future__ import annotations

import pytest
import torch
from safetensors.torch import load_file, save_file

from morph.errors import CheckpointError, ConfigError, WeightsNotFoundError
from morph.testing.diffusion import predict_branches
from morph_diffusion.lora import LoRAPrior


def _lora(tiny_models, loras, weights=(), fuse=True) -> LoRAPrior:
    return LoRAPrior(LoRAPrior.Config(model=str(tiny_models.sd15), loras=[str(p) for p in loras],
                                      lora_weights=list(weights), fuse=fuse, device="cpu"))


def _outputs(prior, latents):
    embedding = prior.encode_prompt("a wooden chair", "blurry").cond
    return (embedding, *predict_branches(prior, latents))


@pytest.fixture(scope="module")
def base_outputs(sd15_prior, noisy_latents):
    return _outputs(sd15_prior, noisy_latents)


@pytest.fixture(scope="module")
def kohya_outputs(tiny_models, noisy_latents):
    return _outputs(_lora(tiny_models, [tiny_models.lora_kohya]), noisy_latents)


def test_lora_changes_the_output_and_unfusing_restores_it_bit_for_bit(tiny_models, base_outputs,
                                                                      noisy_latents) -> None:
    prior = _lora(tiny_models, [tiny_models.lora_kohya])
    assert prior.fused
    fused = _outputs(prior, noisy_latents)
    for name, with_lora, base in zip(("text embedding", "uncond", "cond"), fused, base_outputs):
        assert (with_lora - base).abs().max() > 1e-3, f"the LoRA does not change the {name}"
    prior.unfuse()
    unfused = _outputs(prior, noisy_latents)
    for a, b in zip(unfused, fused):
        assert torch.allclose(a, b, rtol=1e-4, atol=1e-5), "unfused adapters disagree with the fused weights"
    prior.remove_loras()
    for restored, base in zip(_outputs(prior, noisy_latents), base_outputs):
        assert torch.equal(restored, base), "unfuse + unload did not restore the base model bit for bit"


def test_kohya_and_peft_files_of_one_lora_give_the_same_output(tiny_models, kohya_outputs, noisy_latents) -> None:
    peft = _outputs(_lora(tiny_models, [tiny_models.lora_peft]), noisy_latents)
    for a, b in zip(kohya_outputs, peft):
        assert torch.allclose(a, b, rtol=1e-5, atol=1e-6)


def test_weights_scale_and_compose(tiny_models, base_outputs, kohya_outputs, noisy_latents) -> None:
    off = _outputs(_lora(tiny_models, [tiny_models.lora_kohya], [0.0], fuse=False), noisy_latents)
    for a, b in zip(off, base_outputs):
        assert torch.allclose(a, b, atol=1e-6), "weight 0 should leave the base model"
    full = kohya_outputs
    halves = _outputs(_lora(tiny_models, [tiny_models.lora_kohya, tiny_models.lora_peft], [0.5, 0.5]), noisy_latents)
    # The same LoRA twice at 0.5 adds the same delta to every layer as once at 1.0.
    for a, b in zip(halves, full):
        assert torch.allclose(a, b, rtol=1e-4, atol=1e-5)
    assert not torch.allclose(_outputs(_lora(tiny_models, [tiny_models.lora_kohya], [0.5]), noisy_latents)[2],
                              full[2], atol=1e-4), "the LoRA weight has no effect"


def _damaged(tiny_models, tmp_path, name, edit) -> str:
    tensors = load_file(str(tiny_models.lora_kohya))
    edit(tensors)
    path = tmp_path / f"{name}.safetensors"
    save_file(tensors, str(path))
    return path


def test_unexpected_keys_are_an_error_naming_them(tiny_models, tmp_path) -> None:
    def add(tensors):
        tensors["lora_unet_no_such_block_to_q.lora_down.weight"] = torch.randn(4, 32)
        tensors["lora_unet_no_such_block_to_q.lora_up.weight"] = torch.randn(32, 4)
        tensors["lora_unet_no_such_block_to_q.alpha"] = torch.tensor(4.0)

    with pytest.raises(CheckpointError, match="lora_unet_no_such_block_to_q"):
        _lora(tiny_models, [_damaged(tiny_models, tmp_path, "extra", add)])


def test_text_encoder_lora_without_out_proj_is_an_error(tiny_models, tmp_path) -> None:
    def drop(tensors):
        for key in [k for k in tensors if "out_proj" in k]:
            del tensors[key]

    with pytest.raises(CheckpointError, match="lora_te_text_model_encoder_layers_0_self_attn_.*out_proj"):
        _lora(tiny_models, [_damaged(tiny_models, tmp_path, "no-out-proj", drop)])


def test_lycoris_keys_are_not_a_lora(tiny_models, tmp_path) -> None:
    def add(tensors):
        tensors["lora_unet_mid_block_attentions_0_proj_in.hada_w1_a"] = torch.randn(4, 4)

    with pytest.raises(CheckpointError, match="hada_w1_a"):
        _lora(tiny_models, [_damaged(tiny_models, tmp_path, "loha", add)])


def test_configuration_errors_name_the_setting(tiny_models, tmp_path) -> None:
    with pytest.raises(ConfigError, match="diffusion.loras"):
        _lora(tiny_models, [])
    with pytest.raises(ConfigError, match="lora_weights"):
        _lora(tiny_models, [tiny_models.lora_kohya], [0.5, 0.5])
    with pytest.raises(WeightsNotFoundError, match="missing.safetensors"):
        _lora(tiny_models, [tmp_path / "missing.safetensors"])
