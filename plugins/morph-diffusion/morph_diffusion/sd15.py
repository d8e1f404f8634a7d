"""``sd15``: Stable Diffusion 1.5 as a single-view diffusion prior (diffusers).

``model`` is a Hub id (served from the Hugging Face cache, downloaded into it when online), a
local diffusers folder, or a single-file checkpoint (a merged community model such as Realistic
Vision) whose component configs come from ``config`` (a local SD1.5 diffusers folder; default:
the cached SD1.5 repository). Renders are resized by the core to ``resolution`` = UNet
``sample_size`` × VAE factor (512) and views are scored independently.
"""

from __future__ import annotations

from dataclasses import dataclass

from diffusers import DDIMScheduler

from .base import DiffusersConfig, DiffusersPrior
from .runtime import resolve_device, resolve_dtype
from .sd_loading import SD15_REPO, load_sd_pipeline, locate_sd_weights

__all__ = ["SD15Prior"]


class SD15Prior(DiffusersPrior):
    name = "sd15"
    api_version = 1
    description = "Stable Diffusion 1.5 (Hub id, diffusers folder or single-file checkpoint), one view at a time"

    @dataclass
    class Config(DiffusersConfig):
        """The shared diffusers settings (:class:`~morph_diffusion.base.DiffusersConfig`) and where SD1.5 comes from."""

        model: str = SD15_REPO  # Hub id, diffusers folder, or single-file .safetensors/.ckpt
        config: str = ""  # single files only: SD1.5 diffusers folder with the component configs

    @classmethod
    def locate_weights(cls, config: "SD15Prior.Config") -> None:
        """Raise ``WeightsNotFoundError`` now when the weights are missing (cheap: nothing is read)."""
        locate_sd_weights(config.model, config.config)

    def __init__(self, config: "SD15Prior.Config | None" = None) -> None:
        self.config = config or self.Config()
        device = resolve_device(self.config.device)
        dtype = resolve_dtype(self.config.dtype, device)
        self.pipeline = load_sd_pipeline(self.config.model, self.config.config)
        scheduler = DDIMScheduler.from_config(self.pipeline.scheduler.config)
        self._setup(tokenizer=self.pipeline.tokenizer, text_encoder=self.pipeline.text_encoder,
                    vae=self.pipeline.vae, unet=self.pipeline.unet, alphas_cumprod=scheduler.alphas_cumprod,
                    prediction_type=scheduler.config.prediction_type, device=device, dtype=dtype,
                    **self._settings(device))
