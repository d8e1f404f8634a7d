"""CFG in the thesis convention, v-prediction conversion, the Eq. 4.13 decomposition, CFG rescale."""

from __future__ import annotations

import pytest
import torch

from morph.errors import ConfigError
from morph.sds.guidance import (alpha_sigma, apply_cfg, cfg_scale_from_guidance_scale, decompose,
                                epsilon_from_output, predict_x0, rescale_x0, v_from_epsilon)


def _alphas() -> torch.Tensor:
    betas = torch.linspace(0.00085**0.5, 0.012**0.5, 1000, dtype=torch.float64) ** 2
    return torch.cumprod(1 - betas, 0).float()


def _draws(seed: int = 0, shape=(4, 4, 8, 8)):
    generator = torch.Generator().manual_seed(seed)
    return [torch.randn(shape, generator=generator) for _ in range(3)]


def test_cfg_is_one_plus_w_cond_minus_w_uncond() -> None:
    eps_u, eps_c, _ = _draws()
    assert torch.allclose(apply_cfg(eps_u, eps_c, 10.0), 11.0 * eps_c - 10.0 * eps_u, atol=1e-5)
    assert torch.allclose(apply_cfg(eps_u, eps_c, 0.0), eps_c, atol=1e-6), "w = 0 must give the conditional prediction"
    assert cfg_scale_from_guidance_scale(50.0) == 49.0  # MVDream's s = 50 is the thesis' w = 49


def test_v_prediction_round_trips() -> None:
    x0, eps, _ = _draws(1)
    t = torch.tensor([20, 300, 700, 980])
    alpha, sigma = alpha_sigma(_alphas(), t)
    latents_t = alpha * x0 + sigma * eps
    v = v_from_epsilon(eps, latents_t, alpha, sigma)
    assert torch.allclose(v, alpha * eps - sigma * x0, atol=1e-4)
    assert torch.allclose(epsilon_from_output(v, latents_t, alpha, sigma, "v_prediction"), eps, atol=1e-4)
    assert torch.allclose(predict_x0(latents_t, eps, alpha, sigma), x0, atol=1e-3)
    assert torch.equal(epsilon_from_output(eps, latents_t, alpha, sigma, "epsilon"), eps)


def test_unknown_prediction_type_is_rejected() -> None:
    x, _, _ = _draws()
    alpha, sigma = alpha_sigma(_alphas(), torch.tensor([1, 2, 3, 4]))
    with pytest.raises(ConfigError, match="sample"):
        epsilon_from_output(x, x, alpha, sigma, "sample")


@pytest.mark.parametrize("cfg_scale", [0.0, 7.5, 49.0])
def test_decomposition_sums_to_the_full_gradient(cfg_scale: float) -> None:
    eps_u, eps_c, noise = _draws(2)
    weight = torch.rand(4, 1, 1, 1)
    parts = decompose(eps_u, eps_c, noise, cfg_scale, weight)
    full = weight * (apply_cfg(eps_u, eps_c, cfg_scale) - noise)
    assert torch.allclose(parts.uncond + parts.cond, full, atol=1e-4)
    assert torch.allclose(parts.uncond, weight * (eps_u - noise))


def test_rescale_matches_the_conditional_std_per_object() -> None:
    x0_cfg, x0_cond, _ = _draws(3, (8, 4, 8, 8))
    x0_cfg = x0_cfg * torch.tensor([3.0] * 4 + [0.5] * 4).reshape(8, 1, 1, 1)
    full = rescale_x0(x0_cfg, x0_cond, 1.0, 4)
    for obj in range(2):
        views = slice(4 * obj, 4 * obj + 4)
        assert float(full[views].std()) == pytest.approx(float(x0_cond[views].std()), rel=1e-4)
    half = rescale_x0(x0_cfg, x0_cond, 0.5, 4)
    assert torch.allclose(half, 0.5 * full + 0.5 * x0_cfg, atol=1e-5)
    assert torch.equal(rescale_x0(x0_cfg, x0_cond, 0.0, 4), x0_cfg)
