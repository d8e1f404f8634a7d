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

from .base import DiffusersPrior
from .precision import EncoderPrecision
from .runtime import MemoryFormat, resolve_device, resolve_dtype, resolve_memory_format
from .sd_loading import SD15_REPO, load_sd_pipeline, locate_sd_weights

__all__ = ["SD15Prior"]


class SD15Prior(DiffusersPrior):
    name = "sd15"
    api_version = 1
    description = "Stable Diffusion 1.5 (Hub id, diffusers folder or single-file checkpoint), one view at a time"

    @dataclass
    class Config:
        """``dtype`` and ``compile_mode`` are text, not Enums: ``model``, ``device`` and ``dtype`` are ``str`` in
        every diffusion plugin's contract (``morph.testing.DiffusionPriorTests``), and torch's compile modes
        have hyphens (``reduce-overhead``). ``resolve_dtype`` checks the dtype when the prior is built."""

        model: str = SD15_REPO  # Hub id, diffusers folder, or single-file .safetensors/.ckpt
        config: str = ""  # single files only: SD1.5 diffusers folder with the component configs
        device: str = ""  # "" = cuda if available, else cpu
        dtype: str = "auto"  # auto = fp16 on CUDA, fp32 on CPU; or fp16, bf16 (Ampere and later), fp32
        gradient_checkpointing: bool = False  # recompute the VAE encoder in backward: less memory
        encoder_precision: EncoderPrecision = EncoderPrecision.fp32  # VAE encoder: fp32, autocast (fp32 weights, half compute, scaled gradient), model
        memory_format: MemoryFormat = MemoryFormat.auto  # auto = channels_last UNet and VAE on CUDA; channels_last, contiguous
        compile: bool = False  # torch.compile the UNet (first step compiles: tens of seconds)
        compile_mode: str = "default"  # torch.compile mode: default, reduce-overhead, max-autotune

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
                    gradient_checkpointing=self.config.gradient_checkpointing,
                    memory_format=resolve_memory_format(self.config.memory_format, device),
                    compile_unet=self.config.compile, compile_mode=self.config.compile_mode,
                    encoder_precision=self.config.encoder_precision)
