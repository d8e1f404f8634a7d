"""The SDS and x0 objectives: their latent gradients equal the formulas, on the FakeDiffusionPrior."""

from __future__ import annotations

import pytest
import torch

from morph.errors import ConfigError
from morph.sds import SDSConfig, distillation_loss, resolve_objective, score_distillation
from morph.sds.guidance import alpha_sigma, apply_cfg, predict_x0, rescale_x0
from morph.testing.diffusion import orbit_views
from morph.testing.fakes import FakeDiffusionPrior


def _prior(num_views: int = 1, prediction_type: str = "epsilon") -> FakeDiffusionPrior:
    return FakeDiffusionPrior(FakeDiffusionPrior.Config(device="cpu", num_views=num_views,
                                                        prediction_type=prediction_type))


def _inputs(prior, batch: int = 4, seed: int = 0):
    generator = torch.Generator().manual_seed(seed)
    latents = torch.randn(batch, 4, 8, 8, generator=generator).requires_grad_(True)
    noise = torch.randn(batch, 4, 8, 8, generator=generator)
    t = torch.tensor([30, 250, 600, 950][:batch]) if prior.num_views == 1 else torch.full((batch,), 600)
    cameras = orbit_views(batch) if prior.num_views > 1 else None
    return latents, noise, t, cameras


def _eps_cfg(prior, latents, noise, t, embedding, cameras, cfg_scale):
    """ε̂_cfg computed here from the prior's raw outputs, independently of the objective."""
    alpha, sigma = alpha_sigma(prior.alphas_cumprod, t)
    latents_t = alpha * latents.detach() + sigma * noise
    out = prior.predict_noise(latents_t, t, embedding, cameras)
    if prior.prediction_type == "v_prediction":
        eps_u, eps_c = (sigma * latents_t + alpha * v for v in (out.uncond, out.cond))
    else:
        eps_u, eps_c = out.uncond, out.cond
    return (1 + cfg_scale) * eps_c - cfg_scale * eps_u, eps_u, eps_c, alpha, sigma, latents_t


@pytest.mark.parametrize("prediction_type", ["epsilon", "v_prediction"])
def test_sds_latent_gradient_is_grad_over_batch(prediction_type: str) -> None:
    prior = _prior(prediction_type=prediction_type)
    embedding = prior.encode_prompt("a chair", "ugly")
    latents, noise, t, _ = _inputs(prior)
    config = SDSConfig(objective="sds", cfg_scale=7.5)
    result = distillation_loss(prior, latents, embedding, None, t, noise, config)
    (grad_latents,) = torch.autograd.grad(result.loss, latents)
    eps_cfg, *_ = _eps_cfg(prior, latents, noise, t, embedding, None, 7.5)
    expected = (1 - prior.alphas_cumprod[t]).reshape(-1, 1, 1, 1) * (eps_cfg - noise) / 4
    assert torch.allclose(grad_latents, expected, rtol=1e-4, atol=1e-6)
    assert result.objective == "sds" and torch.equal(result.t, t)


def test_reconstruction_gradient_is_sigma_over_alpha_times_eps_error() -> None:
    prior = _prior(num_views=4)
    embedding = prior.encode_prompt("a chair", "ugly")
    latents, noise, t, cameras = _inputs(prior)
    config = SDSConfig(objective="x0", cfg_scale=10.0, cfg_rescale=0.0)
    result = distillation_loss(prior, latents, embedding, cameras, t, noise, config)
    (grad_latents,) = torch.autograd.grad(result.loss, latents)
    eps_cfg, _, _, alpha, sigma, _ = _eps_cfg(prior, latents, noise, t, embedding, cameras, 10.0)
    expected = (sigma / alpha) * (eps_cfg - noise) / 4
    assert torch.allclose(grad_latents, expected, rtol=1e-3, atol=1e-5)


def test_reconstruction_with_rescale_pulls_towards_the_rescaled_x0() -> None:
    prior = _prior(num_views=4)
    embedding = prior.encode_prompt("a chair", "ugly")
    latents, noise, t, cameras = _inputs(prior)
    result = distillation_loss(prior, latents, embedding, cameras, t, noise, SDSConfig(objective="x0"))
    (grad_latents,) = torch.autograd.grad(result.loss, latents)
    eps_cfg, _, eps_c, alpha, sigma, latents_t = _eps_cfg(prior, latents, noise, t, embedding, cameras, 10.0)
    x0 = rescale_x0(predict_x0(latents_t, eps_cfg, alpha, sigma), predict_x0(latents_t, eps_c, alpha, sigma), 0.5, 4)
    assert torch.allclose(grad_latents, (latents.detach() - x0) / 4, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("objective", ["sds", "x0"])
def test_logged_part_norms_are_the_thesis_decomposition(objective: str) -> None:
    prior = _prior(num_views=4)
    embedding = prior.encode_prompt("a chair", "ugly")
    latents, noise, t, cameras = _inputs(prior)
    config = SDSConfig(objective=objective, cfg_scale=10.0, cfg_rescale=0.0)
    result = distillation_loss(prior, latents, embedding, cameras, t, noise, config)
    _, eps_u, eps_c, alpha, sigma, _ = _eps_cfg(prior, latents, noise, t, embedding, cameras, 10.0)
    weight = 1 - alpha**2 if objective == "sds" else sigma / alpha
    uncond, cond = weight * (eps_u - noise), 11.0 * weight * (eps_c - eps_u)
    assert result.grad_norm_uncond == pytest.approx(float(uncond.norm()), rel=1e-4)
    assert result.grad_norm_cond == pytest.approx(float(cond.norm()), rel=1e-4)
    assert result.grad_norm == pytest.approx(float((uncond + cond).norm()), rel=1e-3)


def test_clamp_bounds_the_gradient_and_nan_becomes_zero() -> None:
    prior = _prior()
    embedding = prior.encode_prompt("a chair", "ugly")
    latents, noise, t, _ = _inputs(prior)
    noise[0, 0, 0, 0] = float("nan")
    result = distillation_loss(prior, latents, embedding, None, t, noise, SDSConfig(objective="sds", grad_clip=0.05))
    (grad_latents,) = torch.autograd.grad(result.loss, latents)
    assert torch.isfinite(result.loss) and torch.isfinite(grad_latents).all()
    assert float(grad_latents.abs().max()) <= 0.05 / 4 + 1e-7
    assert float(grad_latents.abs().max()) == pytest.approx(0.05 / 4, rel=1e-4), "the clamp never acted"


def test_auto_objective_is_x0_for_multi_view_priors() -> None:
    assert resolve_objective(SDSConfig(), 4) == "x0"
    assert resolve_objective(SDSConfig(), 1) == "sds"
    with pytest.raises(ConfigError, match="sds.objective"):
        resolve_objective(SDSConfig(objective="vsd"), 1)


def test_score_distillation_resizes_renders_and_follows_the_seed() -> None:
    prior = _prior(num_views=4)
    embedding = prior.encode_prompt("a chair", "ugly")
    rgb = torch.rand(4, 3, 32, 32, requires_grad=True)  # prior.resolution is 64
    cameras = orbit_views(4)

    def step(seed: int, at: int = 0):
        return score_distillation(prior, rgb, embedding, cameras, at, SDSConfig(), torch.Generator().manual_seed(seed))

    first, again, other = step(0), step(0), step(1)
    assert torch.equal(first.t, torch.full((4,), 980)), "step 0 must sample t = 980"
    assert first.loss.item() == again.loss.item() and first.loss.item() != other.loss.item()
    assert first.objective == "x0"
    late = step(0, at=8000)
    assert len(set(late.t.tolist())) == 1 and 20 <= int(late.t[0]) <= 500
    first.loss.backward()
    assert rgb.grad is not None and rgb.grad.abs().sum() > 0


def test_a_batch_that_splits_an_object_is_rejected() -> None:
    prior = _prior(num_views=4)
    embedding = prior.encode_prompt("a chair")
    with pytest.raises(ConfigError, match="num_views"):
        score_distillation(prior, torch.rand(6, 3, 64, 64), embedding, orbit_views(6), 0, SDSConfig(),
                           torch.Generator())
