"""Precision and memory switches of the diffusion priors: dtype, memory format, checkpointing, compile.

The CUDA defaults (fp16, channels-last) cannot run here; what can: the settings they resolve
to, the tensors' dtypes and layouts when forced on the CPU (fp16 and bf16 run on the CPU), and
that each switch leaves the SDS gradient what fp32 / the plain path gives, within a stated
tolerance.
"""

from __future__ import annotations

import pytest
import torch

from morph.errors import ConfigError
from morph.sds.config import SDSConfig
from morph.sds.distillation import score_distillation
from morph.testing.diffusion import orbit_views, predict_branches, smooth_images
from morph_diffusion.mvdream import MVDreamPrior
from morph_diffusion.runtime import resolve_dtype, resolve_memory_format
from morph_diffusion.sd15 import SD15Prior


def _sd15(tiny_models, **settings) -> SD15Prior:
    return SD15Prior(SD15Prior.Config(model=str(tiny_models.sd15), device="cpu", **settings))


def _sds_gradient(prior, seed: int = 3) -> torch.Tensor:
    """d SDS loss / d renders [4, 3, 64, 64] at a fixed t and noise (one generator seed)."""
    rgb = smooth_images(seed, 4, 64).requires_grad_(True)
    embedding = prior.encode_prompt("a wooden chair", "blurry")
    cameras = orbit_views(4) if prior.num_views > 1 else None
    torch.manual_seed(0)  # the VAE's latent_dist.sample() draw
    result = score_distillation(prior, rgb, embedding, cameras, 4000, SDSConfig(),
                                torch.Generator().manual_seed(seed))
    result.loss.backward()
    return rgb.grad


def _relative_error(ours: torch.Tensor, reference: torch.Tensor) -> float:
    return float((ours.double() - reference.double()).norm() / reference.double().norm())


def test_auto_is_fp16_and_channels_last_on_cuda_and_fp32_contiguous_on_the_cpu() -> None:
    cuda, cpu = torch.device("cuda"), torch.device("cpu")
    assert resolve_dtype("auto", cuda) == torch.float16 and resolve_dtype("auto", cpu) == torch.float32
    assert resolve_dtype("bf16", cpu) == torch.bfloat16 and resolve_dtype("fp16", cpu) == torch.float16
    assert resolve_memory_format("auto", cuda) == torch.channels_last
    assert resolve_memory_format("auto", cpu) == torch.contiguous_format
    with pytest.raises(ConfigError, match="diffusion.memory_format='nhwc'.*channels_last"):
        resolve_memory_format("nhwc", cpu)


def test_every_module_and_output_has_the_configured_dtype(tiny_models, sd15_prior, noisy_latents) -> None:
    # encoder_precision=model: the VAE encoder too; its default (fp32) is test_encoder_precision's
    bf16 = _sd15(tiny_models, dtype="bf16", encoder_precision="model")
    for prior, dtype in ((sd15_prior, torch.float32), (bf16, torch.bfloat16)):
        for module in (prior.text_encoder, prior.vae, prior.unet):
            assert {p.dtype for p in module.parameters()} == {dtype}
        assert prior.encode_images(smooth_images(0, 2, 64)).dtype == dtype
        embedding = prior.encode_prompt("a chair", "")
        assert embedding.cond.dtype == dtype
        assert prior.predict_noise(noisy_latents, torch.full((4,), 500), embedding).cond.dtype == dtype


@pytest.mark.parametrize("dtype, tolerance", [("fp16", 0.03), ("bf16", 0.15)])
def test_half_precision_sds_gradient_is_close_to_fp32(tiny_models, sd15_prior, dtype, tolerance) -> None:
    # Relative L2 error of the render gradient. The SDS arithmetic stays fp32 (morph.sds); the VAE
    # and UNet run in half precision: fp16 keeps 11 significant bits, bf16 8, and CFG multiplies
    # the UNet's rounding in ε_c − ε_u by w + 1 = 11. Measured: fp16 1.0 %, bf16 8.3 %.
    reference = _sds_gradient(sd15_prior)
    assert reference.abs().sum() > 0
    assert _relative_error(_sds_gradient(_sd15(tiny_models, dtype=dtype)), reference) < tolerance


def test_channels_last_changes_the_layout_not_the_result(tiny_models, sd15_prior, noisy_latents) -> None:
    nhwc = _sd15(tiny_models, memory_format="channels_last")
    assert nhwc.unet.conv_in.weight.is_contiguous(memory_format=torch.channels_last)
    assert nhwc.vae.encoder.conv_in.weight.is_contiguous(memory_format=torch.channels_last)
    assert not sd15_prior.unet.conv_in.weight.is_contiguous(memory_format=torch.channels_last)
    for ours, theirs in zip(predict_branches(nhwc, noisy_latents), predict_branches(sd15_prior, noisy_latents)):
        assert torch.allclose(ours, theirs, atol=1e-5)
    # other convolution kernels, other summation order: float32 rounding only (measured 2e-5)
    assert _relative_error(_sds_gradient(nhwc), _sds_gradient(sd15_prior)) < 1e-4


def _saved_activation_bytes(prior) -> int:
    """Bytes autograd keeps from the VAE encoding of 4 renders until backward."""
    total = 0

    def pack(tensor):
        nonlocal total
        total += tensor.numel() * tensor.element_size()
        return tensor

    rgb = smooth_images(0, 4, 64).requires_grad_(True)
    with torch.autograd.graph.saved_tensors_hooks(pack, lambda tensor: tensor):
        prior.encode_images(rgb)
    return total


def test_gradient_checkpointing_keeps_fewer_activations_and_the_same_sds_gradient(tiny_models, sd15_prior) -> None:
    checkpointed = _sd15(tiny_models, gradient_checkpointing=True)
    assert _saved_activation_bytes(checkpointed) < 0.5 * _saved_activation_bytes(sd15_prior)
    reference = _sds_gradient(sd15_prior)
    assert _relative_error(_sds_gradient(checkpointed), reference) < 1e-5


def test_an_unknown_compile_mode_is_a_config_error(tiny_models) -> None:
    with pytest.raises(ConfigError, match="diffusion.compile_mode='fastest'"):
        _sd15(tiny_models, compile=True, compile_mode="fastest")


def _compiled_mvdream(tiny_models) -> MVDreamPrior:
    return MVDreamPrior(MVDreamPrior.Config(**tiny_models.overrides()["mvdream"], device="cpu", compile=True))


def test_compile_wraps_the_unet_in_place(tiny_models, mvdream_prior) -> None:
    compiled = _compiled_mvdream(tiny_models)
    assert compiled.unet._compiled_call_impl is not None and mvdream_prior.unet._compiled_call_impl is None
    assert type(compiled.unet) is type(mvdream_prior.unet)  # the same module: LoRA, save_pretrained work


@pytest.mark.slow
def test_the_compiled_multiview_unet_traces_and_gives_the_eager_result(tiny_models, mvdream_prior,
                                                                       noisy_latents) -> None:
    # Inductor's C++ code generation for the tiny UNet took 5 min on this shared CPU, so the
    # compiled graph runs on dynamo's "eager" backend here: it still checks that dynamo traces
    # the UNet with the multi-view attention processor and camera embedding, and the result.
    compiled = _compiled_mvdream(tiny_models)
    compiled.unet.compile(backend="eager")
    for ours, theirs in zip(predict_branches(compiled, noisy_latents), predict_branches(mvdream_prior, noisy_latents)):
        assert torch.allclose(ours, theirs, atol=1e-5)
