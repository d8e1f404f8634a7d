"""The VAE encoder's precision (``diffusion.encoder_precision``): gradients below fp16's range survive.

fp16's smallest subnormal is 2⁻²⁴ ≈ 5.96e-8. A render gradient whose entries all lie below it
is what a late SDS step can produce; the plain fp16 backward ("model") turns every entry into
an exact zero, the fp32 encoder (the default) and the scaled autocast backward keep it. The
reference is the same encoder in float64 with the same latent noise draw. Tiny VAE (four
32-channel levels) at 64 px: fp16 runs on the CPU.
"""

from __future__ import annotations

import copy

import pytest
import torch

from morph.errors import ConfigError
from morph.testing.diffusion import smooth_images
from morph_diffusion.precision import DynamicGradientScale, resolve_encoder_precision
from morph_diffusion.sd15 import SD15Prior

FP16_SMALLEST_SUBNORMAL = 2.0**-24
UPSTREAM_SCALE = 1e-9  # the gradient arriving at the latents: far below fp16's range


def _prior(tiny_models, **settings) -> SD15Prior:
    return SD15Prior(SD15Prior.Config(model=str(tiny_models.sd15), device="cpu", **settings))


def _upstream(shape) -> torch.Tensor:
    return UPSTREAM_SCALE * torch.randn(shape, generator=torch.Generator().manual_seed(7), dtype=torch.float64)


def _render_gradient(prior, seed: int = 5) -> torch.Tensor:
    """d (Σ latents · G) / d rgb for 2 renders of 64 px, with G of magnitude 1e-9."""
    rgb = smooth_images(1, 2, 64).requires_grad_(True)
    torch.manual_seed(seed)  # latent_dist.sample()'s draw
    latents = prior.encode_images(rgb)
    (latents.double() * _upstream(latents.shape)).sum().backward()
    return rgb.grad


def _float64_reference(prior_fp32, seed: int = 5) -> torch.Tensor:
    """The same gradient through a float64 copy of the encoder, with the fp32 path's noise draw."""
    vae = copy.deepcopy(prior_fp32.vae).double()
    rgb = smooth_images(1, 2, 64).double().requires_grad_(True)
    moments = vae.quant_conv(vae.encoder(rgb * 2.0 - 1.0))
    mean, logvar = moments.chunk(2, dim=1)
    torch.manual_seed(seed)
    noise = torch.randn(mean.shape, dtype=torch.float32).double()  # as diffusers draws it in fp32
    latents = (mean + torch.exp(0.5 * logvar.clamp(-30.0, 20.0)) * noise) * vae.config.scaling_factor
    (latents * _upstream(latents.shape)).sum().backward()
    return rgb.grad


def _relative_error(ours: torch.Tensor, reference: torch.Tensor) -> float:
    return float((ours.double() - reference).norm() / reference.norm())


@pytest.fixture(scope="module")
def reference(sd15_prior) -> torch.Tensor:
    gradient = _float64_reference(sd15_prior)
    # the premise: every entry is representable in fp32 but below fp16's smallest subnormal
    assert 0 < gradient.abs().max() < FP16_SMALLEST_SUBNORMAL
    return gradient


def test_plain_fp16_backward_turns_the_gradient_to_zero(tiny_models, reference) -> None:
    gradient = _render_gradient(_prior(tiny_models, dtype="fp16", encoder_precision="model"))
    assert gradient.abs().max() == 0, "fp16 kept a gradient below its range"


def test_fp32_encoder_keeps_the_gradient_beside_an_fp16_unet(tiny_models, reference) -> None:
    prior = _prior(tiny_models, dtype="fp16")  # the default encoder_precision: fp32
    assert prior.encoder_precision == "fp32"
    assert {p.dtype for p in prior.vae.encoder.parameters()} | {p.dtype for p in prior.vae.quant_conv.parameters()} \
        == {torch.float32}
    assert {p.dtype for p in prior.unet.parameters()} == {p.dtype for p in prior.vae.decoder.parameters()} \
        == {torch.float16}
    gradient = _render_gradient(prior)
    assert gradient.dtype == torch.float32 and bool((gradient != 0).all())
    # fp32 rounding only (measured 3.7e-6): the encoder's weights were cast from the loaded fp32 ones
    assert _relative_error(gradient, reference) < 1e-5


def test_autocast_with_a_dynamic_scale_keeps_the_gradient(tiny_models, reference) -> None:
    prior = _prior(tiny_models, dtype="fp16", encoder_precision="autocast")
    gradient = _render_gradient(prior)
    # fp16 arithmetic inside the encoder (11 significant bits): measured 5.9e-3 relative, and 2 of
    # 24576 entries, about 4e-4 times the largest, rounded to zero (cancellation, not underflow)
    assert float((gradient == 0).double().mean()) < 1e-3
    assert _relative_error(gradient, reference) < 2e-2
    assert int(prior.gradient_scale.overflows) == 0 and float(prior.gradient_scale.headroom) == 2.0**10


def test_fp32_priors_have_one_path_and_unknown_values_are_config_errors() -> None:
    assert resolve_encoder_precision("autocast", torch.float32) == "model"
    assert resolve_encoder_precision("autocast", torch.float16) == "autocast"
    with pytest.raises(ConfigError, match=r"diffusion.encoder_precision='tf32' is not one of fp32, autocast, model"):
        resolve_encoder_precision("tf32", torch.float16)


def _amplified_backward(scaler: DynamicGradientScale, factor: float) -> torch.Tensor:
    """A half-precision 'encoder' that multiplies the gradient by ``factor`` on its way back."""
    x = torch.ones(8, requires_grad=True)
    box = scaler.box()
    y = (scaler.unscale_input(x, box).half() * factor)
    scaler.scale_output(y, box).sum().backward()
    return x.grad


def test_an_overflow_halves_the_headroom_and_finite_steps_grow_it_back() -> None:
    scaler = DynamicGradientScale("cpu", headroom=2.0**10, growth_interval=2)
    # 1024 × 100 > 65504: the scaled backward overflows, the gradient is non-finite (the step is skipped)
    assert not bool(torch.isfinite(_amplified_backward(scaler, 100.0)).all())
    assert float(scaler.headroom) == 2.0**9 and int(scaler.overflows) == 1
    assert torch.equal(_amplified_backward(scaler, 60.0), torch.full((8,), 60.0))  # 512 × 60 fits, exact
    assert float(scaler.headroom) == 2.0**9
    _amplified_backward(scaler, 60.0)
    assert float(scaler.headroom) == 2.0**10  # two finite steps in a row: doubled, never past the start
    _amplified_backward(scaler, 1.0)
    _amplified_backward(scaler, 1.0)
    assert float(scaler.headroom) == 2.0**10


def test_the_scaled_backward_waits_for_the_device_nowhere(tiny_models) -> None:
    # the scale, its update and the overflow check stay tensors: no host sync is added to a step
    from morph.bench.syncs import count_syncs

    prior = _prior(tiny_models, dtype="fp16", encoder_precision="autocast")
    rgb = smooth_images(1, 2, 64).requires_grad_(True)
    with count_syncs() as syncs:
        latents = prior.encode_images(rgb)
        (latents * 1e-9).sum().backward()
    assert syncs.total == 0, syncs.summary()
    assert rgb.grad.abs().max() > 0
