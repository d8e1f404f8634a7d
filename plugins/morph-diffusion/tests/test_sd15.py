"""sd15: resolution and latent scale from the configs, independent views, gradient checkpointing."""

from __future__ import annotations

import torch

from morph.testing.diffusion import predict_branches, smooth_images
from morph_diffusion.sd15 import SD15Prior


def test_resolution_and_latent_scale_come_from_the_model_configs(sd15_prior) -> None:
    assert sd15_prior.resolution == sd15_prior.unet.config.sample_size * 8 == 64
    rgb = smooth_images(0, 2, 64)
    torch.manual_seed(0)
    latents = sd15_prior.encode_images(rgb)
    torch.manual_seed(0)
    sample = sd15_prior.vae.encode(rgb * 2 - 1).latent_dist.sample()
    assert torch.allclose(latents, sample * sd15_prior.vae.config.scaling_factor, atol=1e-6)
    assert sd15_prior.vae.config.scaling_factor == 0.18215


def test_sd15_treats_views_independently(sd15_prior, noisy_latents) -> None:
    _, cond = predict_branches(sd15_prior, noisy_latents)
    changed = noisy_latents.clone()
    changed[2] += torch.randn_like(changed[2])
    _, cond_changed = predict_branches(sd15_prior, changed)
    assert torch.allclose(cond_changed[[0, 1, 3]], cond[[0, 1, 3]], atol=1e-6)
    assert (cond_changed[2] - cond[2]).abs().max() > 1e-4


def test_gradient_checkpointing_gives_the_same_render_gradient(tiny_models, sd15_prior) -> None:
    checkpointed = SD15Prior(SD15Prior.Config(model=str(tiny_models.sd15), device="cpu", gradient_checkpointing=True))
    assert checkpointed.vae.encoder.gradient_checkpointing and not sd15_prior.vae.encoder.gradient_checkpointing
    gradients = []
    for prior in (sd15_prior, checkpointed):
        rgb = smooth_images(1, 2, 64).requires_grad_(True)
        torch.manual_seed(0)  # the same latent_dist.sample() draw
        prior.encode_images(rgb).square().sum().backward()
        gradients.append(rgb.grad)
    assert gradients[0].abs().sum() > 0
    assert torch.allclose(gradients[0], gradients[1], rtol=1e-4, atol=1e-6)
