"""The VAE encoder's precision: the one module the SDS gradient flows back through.

On CUDA the priors run in half precision (``diffusion.dtype=auto`` = fp16). The UNet and text
encoder run under ``no_grad``, so half precision costs them nothing but rounding. The VAE
encoder is different: the SDS gradient reaches the renders through its backward, and fp16's
smallest subnormal is 2⁻²⁴ ≈ 6e-8, so gradient entries below it — common late in a run, when
w(t)·(ε̂ − ε)/B is small — become exact zeros. ``diffusion.encoder_precision`` picks the path:

* ``fp32`` (default): the encoder (and ``quant_conv``) keep fp32 weights and run in fp32; the
  UNet stays in ``diffusion.dtype``. The safe choice: fp32's range, no scaling to tune.
* ``autocast``: fp32 weights, half-precision compute under ``torch.autocast``, and a dynamic
  gradient scale around the encoder (:class:`DynamicGradientScale`), as
  ``torch.amp.GradScaler`` does for a loss: the gradient arriving at the latents is multiplied
  by a power of two before it enters the half-precision backward and divided by it again, in
  fp32, where it leaves at the renders. Cheaper than ``fp32`` where half-precision
  convolutions are faster; ``morph bench vae_precision`` measures both on the device at hand.
* ``model``: the encoder in ``diffusion.dtype`` like everything else, with a plain backward
  (small gradients underflow in fp16; the least memory).

On the CPU the default dtype is fp32 and the three paths coincide.

Hand-written because GradScaler scales a *loss* for an optimiser it steps itself; here the
gradient is scaled inside one backward pass (between the SDS loss and the renders), and the
scale is chosen from the arriving gradient itself: ``headroom / max|g|`` rounded down to a
power of two (exact in binary floating point), so the largest entry enters the backward near
``headroom`` whatever the step's gradient magnitude. Like GradScaler, an overflow inside the
backward (a non-finite gradient at the renders) halves ``headroom`` and leaves the non-finite
values in place, so the engine skips that step (``morph.run.step``), and ``growth_interval``
finite backwards in a row double it again. Every decision is a tensor operation on the device:
no host synchronisation is added to a step.
"""

from __future__ import annotations


import torch

from morph.config import StrEnum
from morph.errors import ConfigError

__all__ = ["EncoderPrecision", "ENCODER_PRECISIONS", "DynamicGradientScale", "resolve_encoder_precision"]


class EncoderPrecision(StrEnum):
    """``diffusion.encoder_precision`` (member name = value: omegaconf writes an Enum field by name)."""

    fp32 = "fp32"
    autocast = "autocast"
    model = "model"


ENCODER_PRECISIONS = tuple(EncoderPrecision)
_MAX_EXPONENT = 100.0  # the scale stays a finite fp32 number (2**100 ≈ 1.3e30) whatever the gradient


def resolve_encoder_precision(value: str, dtype: torch.dtype) -> str:
    """``diffusion.encoder_precision`` -> "fp32", "autocast" or "model" (all one path for fp32 priors)."""
    if value not in ENCODER_PRECISIONS:
        raise ConfigError(f"diffusion.encoder_precision={value!r} is not one of {', '.join(ENCODER_PRECISIONS)}")
    return "model" if dtype == torch.float32 else str(value)


class DynamicGradientScale:
    """A power-of-two gradient scale around one half-precision backward, kept on ``device``.

    ``headroom``: where the largest gradient entry lands when it enters the half-precision
    backward (fp16's largest value is 65504: 2¹⁰ leaves a factor 64 for the backward to grow
    the gradient before it overflows). ``growth_interval``: finite backwards before headroom
    doubles again after an overflow halved it; it never grows past its initial value.

    Use: ``images = scale.unscale_input(images, box)`` before the encoder,
    ``latents = scale.scale_output(latents, box)`` after it, with one ``box = scale.box()`` per
    forward pass.
    """

    def __init__(self, device: torch.device | str, headroom: float = 2.0**10, growth_interval: int = 1000) -> None:
        self.headroom = torch.tensor(float(headroom), device=device)
        self.max_headroom = float(headroom)
        self.growth_interval = int(growth_interval)
        self.finite_in_a_row = torch.zeros((), dtype=torch.int64, device=device)
        self.overflows = torch.zeros((), dtype=torch.int64, device=device)

    def box(self) -> dict:
        """The per-forward state shared by the two ends: the scale of that backward."""
        return {"scale": None}

    def scale_output(self, latents: torch.Tensor, box: dict) -> torch.Tensor:
        """``latents`` as fp32; in backward the arriving gradient is scaled before it goes on."""
        return _ScaleGradient.apply(latents, self, box)

    def unscale_input(self, images: torch.Tensor, box: dict) -> torch.Tensor:
        """``images`` unchanged; in backward the gradient is divided by the scale (in fp32)."""
        return _UnscaleGradient.apply(images, self, box)

    def choose(self, gradient: torch.Tensor) -> torch.Tensor:
        """The scale for ``gradient``: headroom / max|g| rounded down to a power of two (1 for 0 or non-finite)."""
        peak = gradient.detach().float().abs().amax()
        usable = torch.isfinite(peak) & (peak > 0)
        exponent = torch.floor(torch.log2(self.headroom / torch.where(usable, peak, torch.ones_like(peak))))
        return torch.where(usable, torch.exp2(exponent.clamp(-_MAX_EXPONENT, _MAX_EXPONENT)),
                           torch.ones_like(peak))

    def update(self, finite: torch.Tensor) -> None:
        """After one backward: halve headroom on an overflow, double it after ``growth_interval`` finite ones."""
        in_a_row = torch.where(finite, self.finite_in_a_row + 1, torch.zeros_like(self.finite_in_a_row))
        grow = in_a_row >= self.growth_interval
        headroom = torch.where(finite, torch.where(grow, self.headroom * 2.0, self.headroom), self.headroom * 0.5)
        self.headroom.copy_(headroom.clamp(max=self.max_headroom))
        self.finite_in_a_row.copy_(torch.where(grow, torch.zeros_like(in_a_row), in_a_row))
        self.overflows.add_((~finite).long())


class _ScaleGradient(torch.autograd.Function):
    @staticmethod
    def forward(ctx, latents, scaler, box):
        ctx.scaler, ctx.box, ctx.dtype = scaler, box, latents.dtype
        return latents.float()

    @staticmethod
    def backward(ctx, gradient):
        scale = ctx.scaler.choose(gradient)
        ctx.box["scale"] = scale
        # scaled in fp32, then cast: the cast to half precision is where small entries would vanish
        return (gradient.float() * scale).to(ctx.dtype), None, None


class _UnscaleGradient(torch.autograd.Function):
    @staticmethod
    def forward(ctx, images, scaler, box):
        ctx.scaler, ctx.box = scaler, box
        return images.view_as(images)

    @staticmethod
    def backward(ctx, gradient):
        scale = ctx.box["scale"]
        if scale is None:  # the latents' gradient never arrived (the encoder output was not used)
            return gradient, None, None
        unscaled = gradient.float() / scale
        ctx.scaler.update(torch.isfinite(unscaled).all())
        return unscaled.to(gradient.dtype), None, None
