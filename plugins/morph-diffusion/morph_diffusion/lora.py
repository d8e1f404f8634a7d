"""``lora``: Stable Diffusion 1.5 plus one or more LoRA adapters with weights (needs peft).

``model`` (and ``config``) name the SD1.5 base exactly as for ``sd15``; ``loras`` are local
``.safetensors`` files in kohya/civitai or diffusers/peft format, ``lora_weights`` their scales
(default 1 each). Adapters compose through ``set_adapters`` (the same as
``cross_attention_kwargs={"scale": s}`` for one adapter); with ``fuse`` (default) they are then
fused into the base weights, so a step costs what an SD1.5 step costs.

Every low-rank matrix of every file must reach the model (``lora_check``): a dropped or
unexpected key is a ``CheckpointError``, not a warning. ``unfuse()`` restores the fused layers
to the base weights bit for bit: peft's unmerge subtracts the delta again, which is off by
rounding, so the base weights of the fused layers are kept and copied back.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import torch

from morph.errors import CheckpointError, ConfigError, WeightsNotFoundError

from .lora_check import check_lora_file, read_lora_file, unloaded_keys
from .runtime import quiet_loading
from .sd15 import SD15Prior

__all__ = ["LoRAPrior"]


class LoRAPrior(SD15Prior):
    name = "lora"
    api_version = 1
    description = "Stable Diffusion 1.5 with LoRA adapters (kohya/civitai or diffusers/peft files), weighted"

    @dataclass
    class Config(SD15Prior.Config):
        loras: list[str] = field(default_factory=list)  # .safetensors LoRA files
        lora_weights: list[float] = field(default_factory=list)  # one scale per LoRA; empty = 1.0 each
        fuse: bool = True  # fuse the weighted adapters into the base weights (faster steps)

    def __init__(self, config: "LoRAPrior.Config | None" = None) -> None:
        config = config or self.Config()
        weights = list(config.lora_weights) or [1.0] * len(config.loras)
        if not config.loras:
            raise ConfigError("the lora diffusion prior needs diffusion.loras=[file.safetensors, ...]; "
                              "for plain Stable Diffusion use --diffusion sd15")
        if len(weights) != len(config.loras):
            raise ConfigError(f"diffusion.lora_weights has {len(weights)} values for {len(config.loras)} LoRAs "
                              f"({config.loras}); give one weight per LoRA or none")
        paths = [Path(p).expanduser() for p in config.loras]
        absent = [str(p) for p in paths if not p.is_file()]
        if absent:
            raise WeightsNotFoundError(f"LoRA file(s) not found: {', '.join(absent)}; diffusion.loras takes local "
                                       f".safetensors files (download LoRAs from their publisher first)")
        super().__init__(config)
        self.adapter_names = [f"lora_{i}" for i in range(len(paths))]
        for path, adapter in zip(paths, self.adapter_names):
            self._load_adapter(path, adapter)
        self.pipeline.set_adapters(self.adapter_names, adapter_weights=weights)
        self.lora_weights = weights
        self._base_weights: dict[str, torch.Tensor] = {}
        if config.fuse:
            self.fuse()

    def _adapter_weights(self, adapter: str) -> list[torch.Tensor]:
        return [param for component in (self.unet, self.text_encoder)
                for name, param in component.named_parameters()
                if (".lora_A." in name or ".lora_B." in name) and name.endswith(f".{adapter}.weight")]

    def _load_adapter(self, path: Path, adapter: str) -> None:
        tensors = read_lora_file(path)
        check_lora_file(path, tensors)
        with quiet_loading(), warnings.catch_warnings():
            # peft warns about several adapters and unplaced keys; unloaded_keys reports the latter.
            warnings.filterwarnings("ignore", module=r"peft\.")
            try:
                self.pipeline.load_lora_weights(str(path), adapter_name=adapter)
            except (ValueError, RuntimeError, KeyError) as exc:
                raise CheckpointError(f"LoRA {path} does not fit this SD1.5 model: {type(exc).__name__}: "
                                      f"{str(exc)[:400]}") from exc
        dropped = unloaded_keys(tensors, self._adapter_weights(adapter))
        if dropped:
            raise CheckpointError(f"LoRA {path}: {len(dropped)} of its matrices matched no layer of the model "
                                  f"and would be dropped, e.g. {', '.join(dropped[:4])}; the file is for another "
                                  f"base model or in an unsupported layout")

    # -- fusing -------------------------------------------------------------------------------

    def _lora_layers(self):
        from peft.tuners.lora import LoraLayer

        for prefix, component in (("unet", self.unet), ("text_encoder", self.text_encoder)):
            for name, module in component.named_modules():
                if isinstance(module, LoraLayer):
                    yield f"{prefix}.{name}", module

    def fuse(self) -> None:
        """Fuse the weighted adapters into the base layers (keeps the base weights for ``unfuse``)."""
        if self._base_weights:
            return
        self._base_weights = {name: layer.base_layer.weight.detach().to("cpu", copy=True)
                              for name, layer in self._lora_layers()}
        self.pipeline.fuse_lora(adapter_names=self.adapter_names, lora_scale=1.0)

    def unfuse(self) -> None:
        """Undo ``fuse``: the base layers get their original weights back, bit for bit."""
        if not self._base_weights:
            return
        self.pipeline.unfuse_lora()
        with torch.no_grad():
            for name, layer in self._lora_layers():
                layer.base_layer.weight.copy_(self._base_weights[name])
        self._base_weights = {}

    @property
    def fused(self) -> bool:
        return bool(self._base_weights)

    def remove_loras(self) -> None:
        """Unfuse and unload every adapter: the prior is plain SD1.5 again."""
        self.unfuse()
        self.pipeline.unload_lora_weights()
        self.adapter_names = []
