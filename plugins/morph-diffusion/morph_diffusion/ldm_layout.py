"""Write diffusers weights in the original (LDM / CompVis) checkpoint layout.

diffusers reads LDM checkpoints (``convert_ldm_unet_checkpoint``, ``convert_ldm_vae_checkpoint``)
but ships no writer for them in the package: its ``scripts/convert_diffusers_to_original_*``
hard-code SD's 4 levels × 2 layers. Tests need LDM-layout files of *tiny* models (an official
MVDream ``.pt``, a civitai-style single-file SD1.5) so that the real loading paths run offline,
so this module derives the LDM key of every diffusers key from the model's config, for any
number of levels and layers. ``plugins/morph-diffusion/tests`` checks that diffusers' own converters
map the result back bit for bit.

Key scheme (``L`` = layers per block, ``n`` = levels): down level ``i``, layer ``j`` →
``input_blocks.{1 + i(L+1) + j}`` (``.0`` resnet, ``.1`` transformer), its downsampler →
``input_blocks.{(i+1)(L+1)}.0.op``; mid → ``middle_block.{0,1,2}``; up level ``i``, layer ``j``
(L + 1 layers) → ``output_blocks.{i(L+1) + j}``, its upsampler → ``.1.conv`` or, after a
transformer, ``.2.conv``.
"""

from __future__ import annotations

import torch

__all__ = ["unet_to_ldm", "vae_to_ldm", "clip_text_to_ldm", "UNET_PREFIX", "VAE_PREFIX", "CLIP_PREFIX"]

UNET_PREFIX = "model.diffusion_model."
VAE_PREFIX = "first_stage_model."
CLIP_PREFIX = "cond_stage_model.transformer.text_model."

_UNET_TOP = {
    "time_embedding.linear_1": "time_embed.0",
    "time_embedding.linear_2": "time_embed.2",
    "class_embedding.linear_1": "label_emb.0.0",
    "class_embedding.linear_2": "label_emb.0.2",
    "conv_in": "input_blocks.0.0",
    "conv_norm_out": "out.0",
    "conv_out": "out.2",
}
_UNET_RESNET = {"norm1": "in_layers.0", "conv1": "in_layers.2", "norm2": "out_layers.0",
                "conv2": "out_layers.3", "time_emb_proj": "emb_layers.1", "conv_shortcut": "skip_connection"}
_VAE_ATTENTION = {"group_norm": "norm", "to_q": "q", "to_k": "k", "to_v": "v", "to_out.0": "proj_out"}


def _unet_prefix_map(config) -> dict[str, str]:
    """diffusers module prefix -> LDM module prefix for one UNet2DConditionModel config."""
    layers = config["layers_per_block"]
    levels = len(config["block_out_channels"])
    prefixes = {}
    for i in range(levels):
        for j in range(layers):
            index = 1 + i * (layers + 1) + j
            prefixes[f"down_blocks.{i}.resnets.{j}."] = f"input_blocks.{index}.0."
            prefixes[f"down_blocks.{i}.attentions.{j}."] = f"input_blocks.{index}.1."
        if i < levels - 1:
            prefixes[f"down_blocks.{i}.downsamplers.0.conv."] = f"input_blocks.{(i + 1) * (layers + 1)}.0.op."
    prefixes["mid_block.resnets.0."] = "middle_block.0."
    prefixes["mid_block.attentions.0."] = "middle_block.1."
    prefixes["mid_block.resnets.1."] = "middle_block.2."
    for i, block_type in enumerate(config["up_block_types"]):
        has_attention = "CrossAttn" in block_type
        for j in range(layers + 1):
            index = i * (layers + 1) + j
            prefixes[f"up_blocks.{i}.resnets.{j}."] = f"output_blocks.{index}.0."
            prefixes[f"up_blocks.{i}.attentions.{j}."] = f"output_blocks.{index}.1."
        if i < levels - 1:
            last = i * (layers + 1) + layers
            prefixes[f"up_blocks.{i}.upsamplers.0.conv."] = f"output_blocks.{last}.{2 if has_attention else 1}.conv."
    return prefixes


def unet_to_ldm(state_dict: dict[str, torch.Tensor], config, class_embedding_name: str = "label_emb.0") -> dict:
    """diffusers UNet2DConditionModel state dict -> LDM keys (without ``model.diffusion_model.``).

    ``class_embedding_name``: LDM name of the class/camera MLP; MVDream calls it ``camera_embed``.
    """
    prefixes = _unet_prefix_map(config)
    converted = {}
    for key, value in state_dict.items():
        module, _, param = key.rpartition(".")
        if module in _UNET_TOP:
            target = _UNET_TOP[module].replace("label_emb.0", class_embedding_name, 1)
            converted[f"{target}.{param}"] = value
            continue
        for diffusers_prefix, ldm_prefix in prefixes.items():
            if key.startswith(diffusers_prefix):
                rest = key[len(diffusers_prefix):]
                if ".resnets." in diffusers_prefix:
                    head, _, tail = rest.partition(".")
                    rest = f"{_UNET_RESNET.get(head, head)}.{tail}"
                converted[ldm_prefix + rest] = value
                break
        else:
            raise KeyError(f"no LDM name for UNet key {key!r}")
    return converted


def vae_to_ldm(state_dict: dict[str, torch.Tensor], config) -> dict:
    """diffusers AutoencoderKL state dict -> LDM keys (without ``first_stage_model.``).

    The mid-block attention is a 1×1 convolution in LDM: linear weights gain two unit dims.
    """
    levels = len(config["block_out_channels"])
    converted = {}
    for key, value in state_dict.items():
        parts = key.split(".")
        side = parts[0]
        if parts[1:2] == ["down_blocks"]:
            i = parts[2]
            if parts[3] == "resnets":
                new = f"{side}.down.{i}.block.{parts[4]}." + _vae_resnet(parts[5:])
            else:  # downsamplers.0.conv.*
                new = f"{side}.down.{i}.downsample.conv.{parts[-1]}"
        elif parts[1:2] == ["up_blocks"]:
            block = levels - 1 - int(parts[2])
            if parts[3] == "resnets":
                new = f"{side}.up.{block}.block.{parts[4]}." + _vae_resnet(parts[5:])
            else:  # upsamplers.0.conv.*
                new = f"{side}.up.{block}.upsample.conv.{parts[-1]}"
        elif parts[1:3] == ["mid_block", "resnets"]:
            new = f"{side}.mid.block_{int(parts[3]) + 1}." + _vae_resnet(parts[4:])
        elif parts[1:3] == ["mid_block", "attentions"]:
            name = ".".join(parts[4:-1])
            new = f"{side}.mid.attn_1.{_VAE_ATTENTION[name]}.{parts[-1]}"
            if value.ndim == 2:
                value = value[:, :, None, None]
        elif len(parts) == 3 and parts[1] == "conv_norm_out":
            new = f"{side}.norm_out.{parts[2]}"
        else:  # conv_in, conv_out, quant_conv, post_quant_conv keep their names
            new = key
        converted[new] = value
    return converted


def _vae_resnet(parts: list[str]) -> str:
    name = ".".join(parts)
    return name.replace("conv_shortcut", "nin_shortcut")


def clip_text_to_ldm(state_dict: dict[str, torch.Tensor]) -> dict:
    """transformers CLIPTextModel state dict -> SD1.x checkpoint keys (with ``cond_stage_model.``).

    transformers 5 dropped the ``text_model.`` level that SD1.x checkpoints carry; put it back.
    """
    return {CLIP_PREFIX + key.removeprefix("text_model."): value for key, value in state_dict.items()}
