"""Conformance suite for ``DiffusionPrior`` plugins.

    from morph.testing import DiffusionPriorTests

    class TestMyPrior(DiffusionPriorTests):
        plugin = MyPrior
        config_overrides = {"model": "/path/to/weights"}

Checks what ``morph.sds.score_distillation`` and the engine rely on: class attributes and an
omegaconf-compatible ``Config`` with ``model``, ``device`` and ``dtype``; ``num_views`` 1 or
a group size, ``resolution``, a decreasing ``alphas_cumprod`` and a known ``prediction_type``;
deterministic prompt embeddings [1, L, D] with the negative prompt in the unconditional slot;
``encode_images`` giving latents of resolution / f with gradients reaching the renders;
deterministic, finite noise predictions that depend on the prompt and the timestep; views
scored independently by single-view priors, jointly (and camera-dependently) by multi-view
ones; and one full SDS step for each objective. A plugin is free to compute in fp16 on a GPU:
comparisons use ``rtol``/``atol``.

A subclass whose config needs a value known only at test time (weights written into a tmp
folder) overrides the ``plugin_config`` fixture. When the weights are missing
(``WeightsNotFoundError``) the suite is skipped with that message.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import pytest
import torch

from ..errors import MorphError
from ..protocols import DiffusionPrior, EncodesPromptBatch
from ..render.cameras import orbit_cameras
from .contract import PluginContractTests

__all__ = ["DiffusionPriorTests", "orbit_views", "predict_branches", "smooth_images"]


def orbit_views(num_views: int, first_azimuth: float = 0.0, elevation: float = 15.0):
    """``num_views`` cameras evenly spaced in azimuth around the normalised object."""
    azimuths = [first_azimuth + i * 360.0 / num_views for i in range(num_views)]
    return orbit_cameras(azimuths, elevation, 40.0, 2.0)


def predict_branches(prior, latents: torch.Tensor, prompt: str = "a wooden chair", t: int = 500, cameras=None
                     ) -> tuple[torch.Tensor, torch.Tensor]:
    """Both classifier-free-guidance branches of ``prior`` for one timestep ``t`` on ``latents`` [B, C, h, w]
    (negative prompt "blurry"; a multi-view prior sees :func:`orbit_views` unless ``cameras`` are given):
    (unconditional, conditional) noise predictions [B, C, h, w] as float32 CPU tensors."""
    embedding = prior.encode_prompt(prompt, "blurry")
    if cameras is None and prior.num_views > 1:
        cameras = orbit_views(latents.shape[0])
    out = prior.predict_noise(latents, torch.full((latents.shape[0],), t), embedding, cameras)
    return out.uncond.float().cpu(), out.cond.float().cpu()


def smooth_images(seed: int, count: int, size: int) -> torch.Tensor:
    """[count, 3, size, size] float32 in [0, 1]: seeded low-frequency images (render-like, not noise)."""
    generator = torch.Generator().manual_seed(seed)
    coarse = torch.rand(count, 3, 4, 4, generator=generator)
    return torch.nn.functional.interpolate(coarse, size=(size, size), mode="bilinear", align_corners=False)


class DiffusionPriorTests(PluginContractTests):
    """Base class: set ``plugin`` (and ``config_overrides``) in a subclass."""

    plugin: ClassVar[type]
    config_overrides: ClassVar[dict[str, Any]] = {}
    prompts: ClassVar[tuple[str, str]] = ("a wooden chair", "an old sea captain with a grey beard")
    negative_prompt: ClassVar[str] = "blurry, low quality"
    #: tolerance of "same input, same output" comparisons (fp16 GPU kernels may differ slightly)
    rtol: ClassVar[float] = 1e-4
    atol: ClassVar[float] = 1e-5

    # -- fixtures -------------------------------------------------------------------------------

    @pytest.fixture(scope="class")
    @classmethod
    def prior(cls, plugin_config) -> Any:
        return cls.construct(plugin_config)

    @pytest.fixture(scope="class")
    @classmethod
    def embedding(cls, prior):
        return prior.encode_prompt(cls.prompts[0], cls.negative_prompt)

    @pytest.fixture(scope="class")
    @classmethod
    def latents(cls, prior) -> torch.Tensor:
        with torch.no_grad():
            return prior.encode_images(smooth_images(0, cls._batch(prior), prior.resolution)).float()

    @staticmethod
    def _batch(prior) -> int:
        return 2 if prior.num_views == 1 else prior.num_views

    @staticmethod
    def _cameras(prior, first_azimuth: float = 0.0):
        batch = DiffusionPriorTests._batch(prior)
        return orbit_views(batch, first_azimuth)

    def _predict(self, prior, latents, t, embedding, cameras=None):
        t = torch.full((latents.shape[0],), int(t), dtype=torch.long)
        out = prior.predict_noise(latents, t, embedding, cameras if cameras is not None else self._cameras(prior))
        return out.uncond.float().cpu(), out.cond.float().cpu()

    def _close(self, a: torch.Tensor, b: torch.Tensor) -> bool:
        return torch.allclose(a, b, rtol=self.rtol, atol=self.atol)

    # -- class and config -----------------------------------------------------------------------

    def test_config_has_model_device_and_dtype(self) -> None:
        # The engine sets diffusion.device; `morph run --diffusion-path X` sets diffusion.model=X.
        fields = {f.name: f for f in dataclasses.fields(self.plugin.Config)}
        for name in ("model", "device", "dtype"):
            assert name in fields and fields[name].type in (str, "str"), f"Config lacks `{name}: str`"

    # -- attributes -----------------------------------------------------------------------------

    def test_is_a_diffusion_prior(self, prior) -> None:
        assert isinstance(prior, DiffusionPrior)

    def test_views_and_resolution(self, prior) -> None:
        assert isinstance(prior.num_views, int) and prior.num_views >= 1
        assert isinstance(prior.resolution, int) and prior.resolution > 0 and prior.resolution % 8 == 0

    def test_alphas_cumprod_is_a_noise_schedule(self, prior) -> None:
        alphas = prior.alphas_cumprod
        assert alphas.ndim == 1 and alphas.shape[0] >= 2 and alphas.dtype == torch.float32
        assert (alphas > 0).all() and (alphas <= 1).all(), "ᾱ_t must lie in (0, 1]"
        assert (alphas[1:] < alphas[:-1]).all(), "ᾱ_t must decrease with t (more noise at larger t)"

    def test_prediction_type_is_known(self, prior) -> None:
        assert prior.prediction_type in ("epsilon", "v_prediction")

    # -- text -----------------------------------------------------------------------------------

    def test_prompt_embedding(self, prior, embedding) -> None:
        assert embedding.cond.ndim == 3 and embedding.cond.shape[0] == 1
        assert embedding.uncond.shape == embedding.cond.shape
        assert torch.isfinite(embedding.cond.float()).all() and torch.isfinite(embedding.uncond.float()).all()
        assert embedding.prompt == self.prompts[0] and embedding.negative_prompt == self.negative_prompt

    def test_prompt_embedding_is_deterministic_and_prompt_dependent(self, prior, embedding) -> None:
        again = prior.encode_prompt(self.prompts[0], self.negative_prompt)
        assert self._close(again.cond.float().cpu(), embedding.cond.float().cpu())
        other = prior.encode_prompt(self.prompts[1], self.negative_prompt)
        assert not self._close(other.cond.float().cpu(), embedding.cond.float().cpu()), "the prompt is ignored"
        assert not self._close(embedding.uncond.float().cpu(), embedding.cond.float().cpu()), \
            "the negative prompt does not reach the unconditional slot"

    def test_a_batch_of_prompts_encodes_as_each_prompt_alone(self, prior, embedding) -> None:
        if not isinstance(prior, EncodesPromptBatch):
            pytest.skip("the prior encodes one prompt a call (no encode_prompts)")
        batch = prior.encode_prompts(list(self.prompts), self.negative_prompt)
        assert [one.prompt for one in batch] == list(self.prompts)
        assert self._close(batch[0].cond.float().cpu(), embedding.cond.float().cpu())
        assert self._close(batch[0].uncond.float().cpu(), embedding.uncond.float().cpu())
        other = prior.encode_prompt(self.prompts[1], self.negative_prompt)
        assert self._close(batch[1].cond.float().cpu(), other.cond.float().cpu())

    # -- images ---------------------------------------------------------------------------------

    def test_encode_images_shape(self, prior, latents) -> None:
        batch = self._batch(prior)
        assert latents.ndim == 4 and latents.shape[0] == batch
        factor = prior.resolution // latents.shape[-1]
        assert latents.shape[-1] * factor == prior.resolution and latents.shape[-2] == latents.shape[-1]
        assert torch.isfinite(latents).all()

    def test_encode_images_is_differentiable(self, prior) -> None:
        rgb = smooth_images(1, self._batch(prior), prior.resolution).requires_grad_(True)
        prior.encode_images(rgb).float().square().mean().backward()
        assert rgb.grad is not None, "no gradient reaches the renders through encode_images"
        assert torch.isfinite(rgb.grad).all() and rgb.grad.abs().sum() > 0

    # -- noise ----------------------------------------------------------------------------------

    def test_predict_noise_shape_and_determinism(self, prior, latents, embedding) -> None:
        uncond, cond = self._predict(prior, latents, 500, embedding)
        assert uncond.shape == latents.shape and cond.shape == latents.shape
        assert torch.isfinite(uncond).all() and torch.isfinite(cond).all()
        again_uncond, again_cond = self._predict(prior, latents.clone(), 500, embedding)
        assert self._close(uncond, again_uncond) and self._close(cond, again_cond), "predict_noise is not deterministic"

    def test_predict_noise_depends_on_prompt_and_timestep(self, prior, latents, embedding) -> None:
        uncond, cond = self._predict(prior, latents, 500, embedding)
        assert not self._close(uncond, cond), "the two CFG branches agree: the text conditioning is ignored"
        _, cond_later = self._predict(prior, latents, 900, embedding)
        assert not self._close(cond, cond_later), "the prediction ignores the timestep"

    def test_single_view_priors_score_views_independently(self, prior, latents, embedding) -> None:
        if prior.num_views != 1:
            pytest.skip("multi-view prior: views are scored jointly")
        _, cond = self._predict(prior, latents, 500, embedding)
        changed = latents.clone()
        changed[0] = torch.randn_like(changed[0])
        _, cond_changed = self._predict(prior, changed, 500, embedding)
        assert self._close(cond[1:], cond_changed[1:]), "changing one view changed the prediction of another"
        assert not self._close(cond[:1], cond_changed[:1])

    def test_multi_view_priors_score_views_jointly(self, prior, latents, embedding) -> None:
        if prior.num_views == 1:
            pytest.skip("single-view prior")
        _, cond = self._predict(prior, latents, 500, embedding)
        changed = latents.clone()
        changed[0] = torch.randn_like(changed[0])
        _, cond_changed = self._predict(prior, changed, 500, embedding)
        for view in range(1, prior.num_views):
            assert not self._close(cond[view], cond_changed[view]), \
                f"changing view 0 left view {view} unchanged: views are not attended jointly"

    def test_multi_view_priors_use_the_cameras(self, prior, latents, embedding) -> None:
        if prior.num_views == 1:
            pytest.skip("single-view prior: cameras are not an input")
        _, cond = self._predict(prior, latents, 500, embedding, self._cameras(prior, 0.0))
        _, cond_turned = self._predict(prior, latents, 500, embedding, self._cameras(prior, 45.0))
        assert not self._close(cond, cond_turned), "the prediction ignores the cameras"

    def test_multi_view_priors_reject_partial_groups(self, prior, latents, embedding) -> None:
        if prior.num_views == 1:
            pytest.skip("single-view prior")
        with pytest.raises(MorphError):
            prior.predict_noise(latents[:-1], torch.full((latents.shape[0] - 1,), 500), embedding,
                                orbit_views(latents.shape[0] - 1))

    # -- one SDS step ---------------------------------------------------------------------------

    @pytest.mark.parametrize("objective", ["sds", "x0"])
    def test_score_distillation_step(self, prior, embedding, objective) -> None:
        from ..sds import SDSConfig, score_distillation

        batch = self._batch(prior)
        rgb = smooth_images(2, batch, 32).requires_grad_(True)  # resized to prior.resolution by the core
        config = SDSConfig(objective=objective, timestep_per_sample=True)
        generator = torch.Generator().manual_seed(0)
        result = score_distillation(prior, rgb, embedding, self._cameras(prior), 8000, config, generator)
        assert result.objective == objective and result.loss.ndim == 0 and torch.isfinite(result.loss)
        assert result.t.shape == (batch,) and int(result.t.min()) >= 20 and int(result.t.max()) <= 500
        assert all(math.isfinite(v) for v in (result.grad_norm, result.grad_norm_uncond, result.grad_norm_cond))
        result.loss.backward()
        assert rgb.grad is not None and torch.isfinite(rgb.grad).all() and rgb.grad.abs().sum() > 0
