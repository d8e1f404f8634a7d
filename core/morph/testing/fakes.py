"""``FakeDiffusionPrior``: a real, tiny, deterministic DiffusionPrior that needs no weights.

Like httpx's ``MockTransport``, it is a working implementation of the protocol, not a mock: its
"VAE" is an 8×8 average pool followed by a fixed 1×1 projection (differentiable, so gradients
reach the renders), its "UNet" a fixed random two-layer convolution that sees the timestep,
the text embedding, and — with ``num_views = 4`` — the cameras and the mean of the other views
of the same object (so views interact, as in MVDream). Weights come from ``seed``. Use it for
engine and batch tests::

    from morph.registry import register_plugin
    from morph.testing.fakes import FakeDiffusionPrior

    register_plugin("diffusion", FakeDiffusionPrior)          # then diffusion.name=fake
    prior = FakeDiffusionPrior(FakeDiffusionPrior.Config(num_views=4))

It passes ``DiffusionPriorTests`` like any real prior.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from ..config.fields import StrEnum
from ..errors import ConfigError, RunError
from ..types import Cameras, NoisePrediction, PromptEmbedding

__all__ = ["FakeDiffusionPrior", "PredictionType"]

_VAE_FACTOR = 8
_HIDDEN = 16
_TIME_FEATURES = 8


class PredictionType(StrEnum):
    """``diffusion.prediction_type`` of the fake (member name = value, as omegaconf writes an Enum field)."""

    epsilon = "epsilon"
    v_prediction = "v_prediction"


class FakeDiffusionPrior:
    name = "fake"
    api_version = 1
    description = "Tiny deterministic diffusion prior without weights (tests and examples)"

    @dataclass
    class Config:
        model: str = ""  # unused: the fake has no weights (present because every diffusion Config has it)
        device: str = ""  # "" = cuda if available, else cpu
        dtype: str = "auto"  # the fake always computes in float32
        num_views: int = 1  # 1: views independent; >1: groups of views of one object, with cameras
        resolution: int = 64  # image side; latents are resolution / 8
        latent_channels: int = 4
        prediction_type: PredictionType = PredictionType.epsilon  # or "v_prediction"
        embedding_tokens: int = 8
        embedding_dim: int = 16
        num_train_timesteps: int = 1000
        seed: int = 0

    def __init__(self, config: "FakeDiffusionPrior.Config | None" = None) -> None:
        self.config = config = config or self.Config()
        if config.num_views < 1 or config.resolution % _VAE_FACTOR:
            raise ConfigError(f"fake prior: num_views must be >= 1 and resolution a multiple of {_VAE_FACTOR}; "
                              f"got num_views={config.num_views}, resolution={config.resolution}")
        if config.prediction_type not in tuple(PredictionType):
            raise ConfigError(f"fake prior: prediction_type={config.prediction_type!r}; use epsilon or v_prediction")
        if config.device in ("", "auto"):
            self.device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
        else:
            self.device = torch.device(config.device)
        self.dtype = torch.float32
        self.num_views = config.num_views
        self.resolution = config.resolution
        self.prediction_type = str(config.prediction_type)
        betas = torch.linspace(0.00085**0.5, 0.012**0.5, config.num_train_timesteps, dtype=torch.float64) ** 2
        self.alphas_cumprod = torch.cumprod(1.0 - betas, dim=0).float().to(self.device)
        self._init_weights()

    def _init_weights(self) -> None:
        config, channels = self.config, self.config.latent_channels
        generator = torch.Generator().manual_seed(config.seed)

        def randn(*shape: int, scale: float) -> torch.Tensor:
            return (torch.randn(*shape, generator=generator) * scale).to(self.device)

        self._encoder = randn(channels, 3, 1, 1, scale=0.5)
        self._token_table = randn(256, config.embedding_dim, scale=1.0)
        self._position = randn(config.embedding_tokens, config.embedding_dim, scale=0.1)
        self._conv_in = randn(_HIDDEN, channels, 3, 3, scale=1.0 / math.sqrt(9 * channels))
        self._time = randn(_HIDDEN, 2 * _TIME_FEATURES, scale=0.5)
        self._text = randn(_HIDDEN, config.embedding_dim, scale=1.0 / math.sqrt(config.embedding_dim))
        self._camera = randn(_HIDDEN, 16, scale=0.25)
        self._mix = randn(_HIDDEN, _HIDDEN, 1, 1, scale=1.0 / math.sqrt(_HIDDEN))
        self._conv_out = randn(channels, _HIDDEN, 3, 3, scale=1.0 / math.sqrt(9 * _HIDDEN))

    # -- protocol -------------------------------------------------------------------------------

    def encode_prompt(self, prompt: str, negative_prompt: str = "") -> PromptEmbedding:
        """[1, tokens, dim] per prompt: a fixed table indexed by the prompt's UTF-8 bytes."""
        return PromptEmbedding(cond=self._embed(prompt), uncond=self._embed(negative_prompt),
                               prompt=prompt, negative_prompt=negative_prompt)

    def _embed(self, text: str) -> torch.Tensor:
        tokens = self.config.embedding_tokens
        codes = list(text.encode("utf-8"))[:tokens]
        ids = torch.tensor(codes + [0] * (tokens - len(codes)), device=self.device)
        return (self._token_table[ids] + self._position)[None]

    def encode_images(self, rgb: torch.Tensor) -> torch.Tensor:
        """rgb [B, 3, H, W] in [0, 1] -> latents [B, C, H/8, W/8], differentiable."""
        if rgb.ndim != 4 or rgb.shape[1] != 3 or rgb.shape[-1] % _VAE_FACTOR or rgb.shape[-2] % _VAE_FACTOR:
            raise RunError(f"fake prior: encode_images expects rgb [B, 3, H, W] with H, W multiples of "
                           f"{_VAE_FACTOR}; got {tuple(rgb.shape)}")
        pooled = F.avg_pool2d(rgb.to(self.device, torch.float32) * 2.0 - 1.0, _VAE_FACTOR)
        return F.conv2d(pooled, self._encoder)

    def predict_noise(self, latents_t: torch.Tensor, t: torch.Tensor, embedding: PromptEmbedding,
                      cameras: Cameras | None = None) -> NoisePrediction:
        batch = latents_t.shape[0]
        if batch % self.num_views:
            raise RunError(f"fake prior scores groups of {self.num_views} views; got a batch of {batch}")
        if self.num_views > 1 and (cameras is None or cameras.num_views != batch):
            raise RunError(f"fake prior with num_views={self.num_views} needs one camera per view "
                           f"({batch}); got {None if cameras is None else cameras.num_views}")
        x = latents_t.to(self.device, torch.float32)
        t = torch.as_tensor(t, device=self.device).reshape(-1).expand(batch).float()
        bias = self._time_features(t) @ self._time.T
        if self.num_views > 1:
            bias = bias + cameras.camera_to_world.to(self.device).reshape(batch, 16) @ self._camera.T
        outputs = [self._denoise(x, bias + embedding_slot.to(self.device).mean(dim=1) @ self._text.T)
                   for embedding_slot in (embedding.uncond, embedding.cond)]
        return NoisePrediction(uncond=outputs[0], cond=outputs[1])

    def _time_features(self, t: torch.Tensor) -> torch.Tensor:
        frequencies = torch.arange(1, _TIME_FEATURES + 1, device=self.device, dtype=torch.float32)
        phase = t[:, None] / self.config.num_train_timesteps * frequencies * math.pi
        return torch.cat([phase.sin(), phase.cos()], dim=1)

    def _denoise(self, x: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
        hidden = torch.tanh(F.conv2d(x, self._conv_in, padding=1) + bias[:, :, None, None])
        if self.num_views > 1:
            groups = hidden.reshape(-1, self.num_views, *hidden.shape[1:])
            shared = groups.mean(dim=1, keepdim=True).expand_as(groups).reshape(hidden.shape)
            hidden = hidden + F.conv2d(shared, self._mix)
        return F.conv2d(hidden, self._conv_out, padding=1)
