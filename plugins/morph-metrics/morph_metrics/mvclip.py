"""The ``mvclip`` metric: multi-view CLIP similarity (thesis §5.2) on onnxruntime, no torch.

    metric = MVCLIPMetric(MVCLIPMetric.Config(model="~/.cache/morph/clip/vit-b-32"))
    metric.score(views, "an old sea captain")            # views [4, 3, H, W] in [0, 1]
    metric.score_color_and_shape(color, shape, prompt)   # {"color": …, "shape": …}

The model folder is written by ``morph metric export-clip`` (see :mod:`morph_metrics.folder`).
Text embeddings are cached per prompt, so scoring color and shape renders of many objects
against one prompt encodes the prompt once.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from morph.errors import UsageError

from .folder import read_clip_folder
from .formula import mv_clip
from .preprocess import pixel_values
from .towers import ClipTowers, onnx_providers

__all__ = ["MVCLIPMetric", "default_model_folder"]


def default_model_folder() -> Path:
    """Where ``export-clip`` puts ViT-B/32 by default: ``<morph cache>/clip/vit-b-32`` (not created here)."""
    from morph.paths import cache_dir

    return cache_dir() / "clip" / "vit-b-32"


class MVCLIPMetric:
    """MV-CLIP = σ · cos(mean of unnormalised view embeddings, text embedding)."""

    name: ClassVar[str] = "mvclip"
    api_version: ClassVar[int] = 1
    description: ClassVar[str] = "Multi-view CLIP score (thesis §5.2) on ONNX CLIP towers (onnxruntime)"

    @dataclass
    class Config:
        #: folder written by `morph metric export-clip`; "" = <morph cache>/clip/vit-b-32
        model: str = ""
        #: cpu, cuda, cuda:N or auto (CUDA when onnxruntime has it)
        device: str = "cpu"
        #: explicit onnxruntime execution providers (overrides device), e.g. [CPUExecutionProvider]
        providers: list[str] = field(default_factory=list)
        #: onnxruntime intra-op threads; 0 = onnxruntime's default
        num_threads: int = 0
        #: views per image-tower call
        batch_size: int = 32

    def __init__(self, config: "MVCLIPMetric.Config | None" = None) -> None:
        self.config = config if config is not None else self.Config()
        folder = Path(self.config.model).expanduser() if self.config.model else default_model_folder()
        self.clip = read_clip_folder(folder)
        #: one line a command prints before scoring ("" when there is nothing to say)
        self.notice = (f"{folder} is a CLIP with random weights (morph dev tiny-models): its scores mean nothing; "
                       f"export a real one with `morph metric export-clip`"
                       if self.clip.manifest.get("random_weights") else "")
        providers = onnx_providers(self.config.device, list(self.config.providers))
        self.towers = ClipTowers(self.clip, providers, self.config.num_threads)
        self._text_cache: dict[str, np.ndarray] = {}

    @property
    def logit_scale(self) -> float:
        """σ read from the exported model (exp of the checkpoint's parameter; 100 for OpenAI CLIP)."""
        return self.clip.logit_scale

    def embed_images(self, views: Any) -> np.ndarray:
        """views [V, 3, H, W] in [0, 1] (numpy, torch, uint8 or PIL list) -> [V, D] float32, unnormalised."""
        return self.towers.image_embeds(pixel_values(views, self.clip.preprocessing), self.config.batch_size)

    def embed_texts(self, prompts: list[str]) -> np.ndarray:
        """prompts -> [P, D] float32 projected text embeddings, unnormalised (cached per prompt)."""
        missing = list(dict.fromkeys(p for p in prompts if p not in self._text_cache))
        if missing:
            for prompt, embed in zip(missing, self.towers.text_embeds(missing)):
                self._text_cache[prompt] = embed
        return np.stack([self._text_cache[p] for p in prompts])

    def score(self, views: Any, prompt: str) -> float:
        """MV-CLIP of one object: views [V, 3, H, W] float in [0, 1] -> float (σ·cosine; higher is better)."""
        return mv_clip(self.embed_images(views), self.embed_texts([prompt])[0], self.logit_scale)

    def score_batch(self, views: list[Any], prompts: list[str]) -> list[float]:
        """One score per (views, prompt) pair; the image tower runs once over all views."""
        if len(views) != len(prompts):
            raise UsageError(f"score_batch got {len(views)} view sets but {len(prompts)} prompts; "
                             f"pass one prompt per object")
        if not views:
            return []
        batches = [pixel_values(v, self.clip.preprocessing) for v in views]
        embeds = self.towers.image_embeds(np.concatenate(batches), self.config.batch_size)
        texts = self.embed_texts(list(prompts))
        bounds = np.cumsum([0] + [len(b) for b in batches])
        return [mv_clip(embeds[bounds[i]:bounds[i + 1]], texts[i], self.logit_scale) for i in range(len(views))]

    def score_color_and_shape(self, color_views: Any, shape_views: Any, prompt: str) -> dict[str, float]:
        """Scores of the albedo-shaded ("color") and textureless ("shape") renders of one object."""
        color, shape = self.score_batch([color_views, shape_views], [prompt, prompt])
        return {"color": color, "shape": shape}
