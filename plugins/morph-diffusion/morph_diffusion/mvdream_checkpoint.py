"""Convert the official MVDream checkpoint (``sd-v2.1-base-4view.pt``) onto stock diffusers modules.

The official file is a plain LDM state dict (read with ``torch.load(weights_only=True)``):
``model.diffusion_model.*`` (the UNet), ``first_stage_model.*`` (the VAE) and
``cond_stage_model.*`` (OpenCLIP; not used — the text encoder comes from an SD2.1-base folder).
The UNet is SD2.1-base plus the camera MLP ``camera_embed.{0,2}``, which maps onto diffusers'
projection class embedding (``label_emb.0.{0,2}`` in LDM names), so diffusers' own
``convert_ldm_unet_checkpoint`` / ``convert_ldm_vae_checkpoint`` do the renaming. Everything a
converter leaves unused, and everything the module still lacks, is a ``CheckpointError`` that
names the keys (diffusers' converters skip unknown keys silently).
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from morph.errors import CheckpointError

from .ldm_layout import UNET_PREFIX, VAE_PREFIX

__all__ = ["MVDREAM_UNET_CONFIG", "load_unet_config", "check_mvdream_keys", "convert_unet", "convert_vae",
           "infer_vae_config"]

#: SD2.1-base at MVDream's 256 px (32² latents), camera as a 16-value projection class embedding
MVDREAM_UNET_CONFIG = {
    "sample_size": 32, "in_channels": 4, "out_channels": 4, "layers_per_block": 2,
    "block_out_channels": [320, 640, 1280, 1280],
    "down_block_types": ["CrossAttnDownBlock2D", "CrossAttnDownBlock2D", "CrossAttnDownBlock2D", "DownBlock2D"],
    "up_block_types": ["UpBlock2D", "CrossAttnUpBlock2D", "CrossAttnUpBlock2D", "CrossAttnUpBlock2D"],
    "cross_attention_dim": 1024, "attention_head_dim": [5, 10, 20, 20], "use_linear_projection": True,
    "flip_sin_to_cos": True, "freq_shift": 0, "norm_num_groups": 32,
    "class_embed_type": "projection", "projection_class_embeddings_input_dim": 16,
}
_CAMERA_LDM, _CAMERA_DIFFUSERS_LDM = "camera_embed.", "label_emb.0."


def _storage_key(tensor: torch.Tensor) -> tuple[int, int]:
    return tensor.untyped_storage().data_ptr(), tensor.storage_offset()


def _unused_keys(source: dict, converted: dict) -> list[str]:
    """Source keys whose tensors the converter did not pass on (it copies or views, never computes)."""
    used = {_storage_key(value) for value in converted.values() if value.numel()}
    return sorted(key for key, value in source.items() if value.numel() and _storage_key(value) not in used)


def load_unet_config(path: str) -> dict:
    """The UNet config: MVDream's default, or a diffusers ``config.json`` (file or folder) for other sizes."""
    if not path:
        return dict(MVDREAM_UNET_CONFIG)
    file = Path(path).expanduser()
    file = file / "config.json" if file.is_dir() else file
    if not file.is_file():
        raise CheckpointError(f"diffusion.unet_config={path!r}: no such file (a diffusers UNet config.json)")
    try:
        config = json.loads(file.read_text())
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"diffusion.unet_config={path!r} is not valid JSON: {exc}") from exc
    if config.get("class_embed_type") != "projection":
        raise CheckpointError(f"{file}: an MVDream UNet config needs class_embed_type='projection' "
                              f"(the camera input), got {config.get('class_embed_type')!r}")
    return config


def check_mvdream_keys(path: Path, keys: list[str]) -> None:
    """Reject checkpoints that are not MVDream's (no UNet, or no camera MLP), naming what is there."""
    if not any(key.startswith(UNET_PREFIX) for key in keys):
        raise CheckpointError(f"{path} is not an LDM checkpoint: no {UNET_PREFIX}* keys (first keys: "
                              f"{', '.join(keys[:3])}); MVDream's is sd-v2.1-base-4view.pt from MVDream/MVDream")
    if not any(key.startswith(UNET_PREFIX + _CAMERA_LDM) for key in keys):
        raise CheckpointError(f"{path} has no camera embedding ({UNET_PREFIX}{_CAMERA_LDM}0.weight, "
                              f"{UNET_PREFIX}{_CAMERA_LDM}2.weight): it is a single-view Stable Diffusion "
                              f"checkpoint, not MVDream; use --diffusion sd15 for SD1.x files")
    if not any(key.startswith(VAE_PREFIX) for key in keys):
        raise CheckpointError(f"{path} has no VAE ({VAE_PREFIX}* keys); the official MVDream file has one")


def _load_checked(module: torch.nn.Module, converted: dict, source: dict, path: Path, hint: str) -> None:
    unused = _unused_keys(source, converted)
    expected = module.state_dict()
    missing = sorted(set(expected) - set(converted))
    mismatched = [f"{key} {tuple(converted[key].shape)} vs {tuple(value.shape)}"
                  for key, value in expected.items() if key in converted and converted[key].shape != value.shape]
    problems = []
    if mismatched:
        problems.append(f"shape mismatches (checkpoint vs model) {'; '.join(mismatched[:4])}")
    if missing:
        problems.append(f"missing keys (diffusers names) {', '.join(missing[:6])}"
                        + (f" and {len(missing) - 6} more" if len(missing) > 6 else ""))
    if unused:
        problems.append(f"unexpected keys {', '.join(unused[:6])}"
                        + (f" and {len(unused) - 6} more" if len(unused) > 6 else ""))
    if problems:
        raise CheckpointError(f"{path} does not match the {type(module).__name__} it should fill: "
                              f"{'; '.join(problems)}. {hint}")
    module.load_state_dict(converted, strict=True, assign=True)


def _empty_module(cls, config: dict):
    from accelerate import init_empty_weights

    with init_empty_weights():
        return cls.from_config(config)


def convert_unet(state_dict: dict, unet_config: dict, path: Path):
    """LDM UNet keys (``model.diffusion_model.*``) -> a UNet2DConditionModel holding those weights."""
    from diffusers import UNet2DConditionModel
    from diffusers.loaders.single_file_utils import convert_ldm_unet_checkpoint

    camera = UNET_PREFIX + _CAMERA_LDM
    source = {UNET_PREFIX + _CAMERA_DIFFUSERS_LDM + k[len(camera):] if k.startswith(camera) else k: v
              for k, v in state_dict.items() if k.startswith(UNET_PREFIX)}
    converted = convert_ldm_unet_checkpoint(source, unet_config)
    unet = _empty_module(UNet2DConditionModel, unet_config)
    _load_checked(unet, converted, source, path,
                  "For a checkpoint of another size pass its diffusers UNet config as diffusion.unet_config=FILE.json")
    return unet


def infer_vae_config(state_dict: dict, latent_size: int) -> dict:
    """An AutoencoderKL config read off the LDM VAE's tensor shapes (SD's norm groups and scale).

    ``latent_size``: the UNet's sample size; the image size is it times the VAE factor.
    """
    encoder = VAE_PREFIX + "encoder."
    down = encoder + "down."
    levels = sorted({int(k[len(down):].split(".")[0]) for k in state_dict if k.startswith(down)})
    if not levels:
        raise CheckpointError(f"the VAE has no encoder blocks ({encoder}down.*)")
    layers = {int(k[len(encoder + "down.0.block."):].split(".")[0])
              for k in state_dict if k.startswith(encoder + "down.0.block.")}
    return {
        "in_channels": int(state_dict[encoder + "conv_in.weight"].shape[1]),
        "out_channels": int(state_dict[VAE_PREFIX + "decoder.conv_out.weight"].shape[0]),
        "block_out_channels": [int(state_dict[f"{encoder}down.{i}.block.0.conv1.weight"].shape[0]) for i in levels],
        "down_block_types": ["DownEncoderBlock2D"] * len(levels),
        "up_block_types": ["UpDecoderBlock2D"] * len(levels),
        "layers_per_block": len(layers),
        "latent_channels": int(state_dict[encoder + "conv_out.weight"].shape[0]) // 2,
        "sample_size": latent_size * 2 ** (len(levels) - 1),
        "scaling_factor": 0.18215,
    }


def convert_vae(state_dict: dict, latent_size: int, path: Path):
    """LDM VAE keys (``first_stage_model.*``) -> an AutoencoderKL holding those weights."""
    from diffusers import AutoencoderKL
    from diffusers.loaders.single_file_utils import convert_ldm_vae_checkpoint

    source = {k: v for k, v in state_dict.items() if k.startswith(VAE_PREFIX)}
    config = infer_vae_config(source, latent_size)
    converted = convert_ldm_vae_checkpoint(source, config)
    vae = _empty_module(AutoencoderKL, config)
    _load_checked(vae, converted, source, path, "The VAE must be Stable Diffusion's AutoencoderKL layout")
    return vae
