"""What sd15, lora and mvdream share: a frozen CLIP text encoder, VAE and UNet on one device.

A prior only encodes and predicts; the SDS objective (timesteps, weighting, CFG) lives in
``morph.sds``. Shapes (``R`` = ``resolution``, ``f`` = VAE downsampling factor, ``C`` = latent
channels, usually 4):

* ``encode_prompt(prompt, negative)`` -> ``PromptEmbedding`` (cond/uncond [1, 77, D]);
  ``encode_prompts(prompts, negative)`` -> one per prompt, the negative encoded once.
* ``encode_images(rgb [B, 3, R, R] in [0, 1])`` -> latents [B, C, R/f, R/f], differentiable
  w.r.t. ``rgb``: ``latent_dist.sample() × vae.config.scaling_factor`` (minus ``shift_factor``
  where the VAE has one); fp32 unless ``encoder_precision`` is "model" (see
  :mod:`morph_diffusion.precision`: the encoder is the only module the gradient flows through).
* ``predict_noise(latents_t [B, C, h, w], t [B] int64, embedding, cameras)`` -> raw UNet
  outputs of both CFG branches, run as one batch [uncond × B, cond × B] under ``no_grad``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import torch

from morph.errors import ConfigError, RunError
from morph.types import Cameras, NoisePrediction, PromptEmbedding

from .precision import DynamicGradientScale, EncoderPrecision, resolve_encoder_precision
from .runtime import COMPILE_MODES, MemoryFormat, out_of_memory_hint, quiet_loading, resolve_memory_format

__all__ = ["DiffusersPrior", "DiffusersConfig"]


@dataclass
class DiffusersConfig:
    """The settings every diffusers-backed prior (sd15, lora, mvdream) shares, said once.

    A prior's ``Config`` subclasses this, gives ``model`` its own default and comment, and adds its
    own fields (they follow these in ``--print-config``). ``dtype`` and ``compile_mode`` are text,
    not Enums: ``model``, ``device`` and ``dtype`` are ``str`` in every diffusion plugin's contract
    (``morph.testing.DiffusionPriorTests``), and torch's compile modes have hyphens
    (``reduce-overhead``). ``resolve_dtype`` checks the dtype when the prior is built.
    """

    model: str = ""  # where the weights come from (each prior says what it takes)
    device: str = ""  # "" = cuda if available, else cpu
    dtype: str = "auto"  # auto = fp16 on CUDA, fp32 on CPU; or fp16, bf16 (Ampere and later), fp32
    gradient_checkpointing: bool = False  # recompute the VAE encoder in backward: less memory
    encoder_precision: EncoderPrecision = EncoderPrecision.fp32  # VAE encoder: fp32, autocast (fp32 weights, half compute, scaled gradient), model
    memory_format: MemoryFormat = MemoryFormat.auto  # auto = channels_last UNet and VAE on CUDA; channels_last, contiguous
    compile: bool = False  # torch.compile the UNet (first step compiles: tens of seconds)
    compile_mode: str = "default"  # torch.compile mode: default, reduce-overhead, max-autotune

_ENCODER_PARTS = ("encoder", "quant_conv")  # AutoencoderKL.encode: encoder -> quant_conv -> moments


def _sample(distribution, dtype: torch.dtype) -> torch.Tensor:
    """mean + std · ε of the VAE's posterior in ``dtype``, ε drawn in fp32 from torch's global generator
    (as diffusers draws it for an fp32 VAE): one seed, the same ε whatever the encoder's precision."""
    noise = torch.randn(distribution.mean.shape, device=distribution.mean.device, dtype=torch.float32)
    return distribution.mean.to(dtype) + distribution.std.to(dtype) * noise.to(dtype)


class DiffusersPrior:
    """Base class of the diffusers-backed priors; subclasses load components and call ``_setup``."""

    num_views: int = 1
    #: settings named when CUDA runs out of memory (subclasses refine it)
    memory_hint = ("set diffusion.gradient_checkpointing=true (the VAE encoder is recomputed in backward), "
                   "keep diffusion.dtype=auto (fp16 on CUDA), or render fewer views per step (camera.num_views)")

    def _settings(self, device: torch.device) -> dict:
        """``_setup``'s runtime arguments from the prior's ``DiffusersConfig`` fields, for ``device``."""
        config = self.config
        return {"gradient_checkpointing": config.gradient_checkpointing,
                "memory_format": resolve_memory_format(config.memory_format, device),
                "compile_unet": config.compile, "compile_mode": config.compile_mode,
                "encoder_precision": config.encoder_precision}

    def _setup(self, *, tokenizer, text_encoder, vae, unet, alphas_cumprod: torch.Tensor, prediction_type: str,
               device: torch.device, dtype: torch.dtype, gradient_checkpointing: bool = False,
               memory_format: torch.memory_format = torch.contiguous_format, compile_unet: bool = False,
               compile_mode: str = "default", encoder_precision: str = "fp32") -> None:
        """Freeze the modules and put them on ``device`` in ``dtype`` (the VAE encoder: see below).

        ``encoder_precision`` (:mod:`morph_diffusion.precision`): "fp32" and "autocast" keep the
        VAE encoder (and ``quant_conv``) in fp32 weights when ``dtype`` is a half type.

        ``memory_format`` applies to the convolutional UNet and VAE; ``gradient_checkpointing``
        recomputes the VAE encoder's blocks in backward (the only module the SDS gradient flows
        through) instead of keeping their activations; ``compile_unet`` wraps the UNet's forward in
        ``torch.compile`` (compiled on the first step: tens of seconds; the module stays the same
        object, so LoRA fusing and ``save_pretrained`` keep working).
        """
        if compile_mode not in COMPILE_MODES:
            raise ConfigError(f"diffusion.compile_mode={compile_mode!r} is not one of {', '.join(COMPILE_MODES)}")
        self.encoder_precision = resolve_encoder_precision(encoder_precision, dtype)
        # the encoder is cast from the loaded weights straight to its own dtype, never through fp16
        fp32_parts = _ENCODER_PARTS if self.encoder_precision != "model" else ()
        with quiet_loading():
            for module in (text_encoder, vae, unet):
                module.requires_grad_(False)
                module.eval()
            for module in (text_encoder, unet):
                module.to(device=device, dtype=dtype)
            for name, part in vae.named_children():
                part.to(device=device, dtype=torch.float32 if name in fp32_parts else dtype)
            for module in (vae, unet):
                module.to(memory_format=memory_format)
        if gradient_checkpointing:
            vae.enable_gradient_checkpointing()
        if compile_unet:
            unet.compile(mode=compile_mode)
        self.memory_format = memory_format
        self.tokenizer, self.text_encoder, self.vae, self.unet = tokenizer, text_encoder, vae, unet
        self.device, self.dtype = device, dtype
        self.gradient_scale = DynamicGradientScale(device) if self.encoder_precision == "autocast" else None
        self.alphas_cumprod = alphas_cumprod.detach().to(device=device, dtype=torch.float32)
        self.prediction_type = prediction_type
        self.vae_scale_factor = 2 ** (len(vae.config.block_out_channels) - 1)
        self.resolution = int(unet.config.sample_size) * self.vae_scale_factor
        self.latent_channels = int(vae.config.latent_channels)

    # -- text ---------------------------------------------------------------------------------

    def encode_prompt(self, prompt: str, negative_prompt: str = "") -> PromptEmbedding:
        """Both CFG slots through the text encoder; the negative prompt fills the unconditional one.

        Each text is tokenised once: its full length is counted (``token_counts``, for the run's
        note on a cut text), then it is cut to the encoder's ``model_max_length`` as the tokenizer's
        own ``truncation=True`` does (the first ``max_length - 1`` tokens and the end token) and
        padded by the tokenizer.
        """
        return self.encode_prompts([prompt], negative_prompt)[0]

    def encode_prompts(self, prompts: Sequence[str], negative_prompt: str = "") -> list[PromptEmbedding]:
        """:meth:`encode_prompt` for several prompts in one text-encoder batch, the negative prompt
        tokenised and encoded once for all (the capability ``morph.protocols.EncodesPromptBatch``)."""
        prompts = list(prompts)
        max_length = int(self.tokenizer.model_max_length)
        full = self.tokenizer([*prompts, negative_prompt], verbose=False).input_ids  # [P + 1] token lists
        cut = [ids if len(ids) <= max_length else ids[:max_length - 1] + ids[-1:] for ids in full]
        tokens = self.tokenizer.pad({"input_ids": cut}, padding="max_length", max_length=max_length,
                                    return_tensors="pt")
        with torch.no_grad():
            hidden = self.text_encoder(tokens.input_ids.to(self.device))[0]  # [P + 1, L, D]
        uncond = hidden[-1:]
        return [PromptEmbedding(cond=hidden[index:index + 1], uncond=uncond, prompt=prompt,
                                negative_prompt=negative_prompt, token_counts=(len(full[index]), len(full[-1])),
                                token_limit=max_length)
                for index, prompt in enumerate(prompts)]

    @property
    def text_encoder_name(self) -> str:
        """How messages name the text encoder, e.g. "the sd15 text encoder (CLIPTokenizer, model_max_length 77)"."""
        return (f"the {getattr(self, 'name', type(self).__name__)} text encoder ({type(self.tokenizer).__name__}, "
                f"model_max_length {self.tokenizer.model_max_length})")

    # -- images -------------------------------------------------------------------------------

    def encode_images(self, rgb: torch.Tensor) -> torch.Tensor:
        """rgb [B, 3, H, W] in [0, 1] -> latents [B, C, H/f, W/f], differentiable.

        fp32 latents from an fp32 or autocast encoder, the prior's dtype with ``encoder_precision="model"``.
        """
        if rgb.ndim != 4 or rgb.shape[1] != 3:
            raise RunError(f"encode_images expects rgb [B, 3, H, W], got shape {tuple(rgb.shape)}")
        if rgb.shape[-1] % self.vae_scale_factor or rgb.shape[-2] % self.vae_scale_factor:
            raise RunError(f"image size {tuple(rgb.shape[-2:])} is not a multiple of the VAE factor "
                           f"{self.vae_scale_factor}; resize to {self.resolution}×{self.resolution}")
        in_model_dtype = self.encoder_precision == "model"
        images = rgb.to(device=self.device, dtype=self.dtype if in_model_dtype else torch.float32) * 2.0 - 1.0
        with out_of_memory_hint(f"VAE-encoding {rgb.shape[0]} images of {rgb.shape[-1]} px", self.memory_hint):
            if self.gradient_scale is None:
                latents = _sample(self.vae.encode(images).latent_dist, images.dtype)
            else:
                box = self.gradient_scale.box()
                images = self.gradient_scale.unscale_input(images, box)
                with torch.autocast(self.device.type, dtype=self.dtype):
                    distribution = self.vae.encode(images).latent_dist
                latents = self.gradient_scale.scale_output(_sample(distribution, torch.float32), box)
        shift = getattr(self.vae.config, "shift_factor", None)
        if shift is not None:
            latents = latents - shift
        return latents * self.vae.config.scaling_factor

    # -- noise --------------------------------------------------------------------------------

    def _unet_kwargs(self, cameras: Cameras | None, batch: int) -> dict:
        """Extra UNet inputs for a batch of ``batch`` views (MVDream adds the camera)."""
        return {}

    def predict_noise(self, latents_t: torch.Tensor, t: torch.Tensor, embedding: PromptEmbedding,
                      cameras: Cameras | None = None) -> NoisePrediction:
        """Raw UNet outputs ([B, C, h, w] each, prior dtype) for the uncond and cond branches."""
        batch = latents_t.shape[0]
        if latents_t.ndim != 4 or latents_t.shape[1] != self.latent_channels:
            raise RunError(f"predict_noise expects latents [B, {self.latent_channels}, h, w], "
                           f"got shape {tuple(latents_t.shape)}")
        if batch % self.num_views:
            raise RunError(f"{type(self).__name__} scores groups of {self.num_views} views of one object, "
                           f"but got a batch of {batch}; use camera.num_views={self.num_views}")
        t = torch.as_tensor(t, device=self.device).long().reshape(-1).expand(batch)
        x = latents_t.to(device=self.device, dtype=self.dtype).contiguous(memory_format=self.memory_format)
        context = torch.cat([embedding.uncond.expand(batch, -1, -1), embedding.cond.expand(batch, -1, -1)])
        kwargs = {key: torch.cat([value, value]) for key, value in self._unet_kwargs(cameras, batch).items()}
        with torch.no_grad(), out_of_memory_hint(f"running the UNet on {2 * batch} latents "
                                                 f"({batch} views × 2 CFG branches)", self.memory_hint):
            out = self.unet(torch.cat([x, x]), torch.cat([t, t]),
                            encoder_hidden_states=context.to(device=self.device, dtype=self.dtype), **kwargs).sample
        uncond, cond = out.chunk(2)
        return NoisePrediction(uncond=uncond, cond=cond)
