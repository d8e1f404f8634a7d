"""SD 2's text path: the OpenCLIP ViT-H text tower as a transformers ``CLIPTextModel``, and SD 2's tokenizer.

MVDream's official checkpoint is an LDM state dict whose ``cond_stage_model.model.*`` keys are
the OpenCLIP text tower MVDream itself loads (``FrozenOpenCLIPEmbedder``: ``token_embedding``,
``positional_embedding``, ``transformer.resblocks.N.{ln_1, attn.in_proj_weight, attn.in_proj_bias,
attn.out_proj, ln_2, mlp.c_fc, mlp.c_proj}``, ``ln_final``, ``text_projection``, ``logit_scale``;
the visual tower is deleted before saving). MVDream conditions on the *penultimate* block
followed by ``ln_final``, which is what SD 2's diffusers ``text_encoder`` is: the same tower
with its last block dropped (23 of 24 layers), read as ``last_hidden_state`` [B, 77, 1024].

:func:`text_encoder_from_checkpoint` builds that model from the checkpoint alone. The renaming
(``resblocks`` → ``encoder.layers``, ``in_proj`` split into q/k/v) is diffusers' own
``convert_open_clip_checkpoint``; its list of keys to skip names block 23 (ViT-H's last), so the
last block is dropped here by count, which is the same for ViT-H and right for any depth. The
shapes give every size but the head count, which follows OpenCLIP's rule ``width // 64``.

The tokenizer's BPE vocabulary is not in the checkpoint. :func:`sd2_tokenizer` reads any CLIP
``tokenizer/`` folder (``vocab.json``, ``merges.txt``) and pads as SD 2 and OpenCLIP do: with
``"!"`` (id 0), where CLIP's own tokenizer pads with ``<|endoftext|>``.
"""

from __future__ import annotations

from pathlib import Path

import torch

from morph.errors import CheckpointError

__all__ = ["OPEN_CLIP_PREFIX", "SD2_PAD_TOKEN", "has_text_tower", "text_encoder_from_checkpoint", "sd2_tokenizer",
           "open_clip_text_config"]

OPEN_CLIP_PREFIX = "cond_stage_model.model."
SD2_PAD_TOKEN = "!"
#: OpenCLIP's text towers use 64-wide attention heads (ViT-H: 1024 wide, 16 heads)
_HEAD_WIDTH = 64
_BLOCKS = OPEN_CLIP_PREFIX + "transformer.resblocks."


def has_text_tower(keys) -> bool:
    """Whether a checkpoint's keys hold an OpenCLIP text tower (``cond_stage_model.model.token_embedding``)."""
    return OPEN_CLIP_PREFIX + "token_embedding.weight" in set(keys)


def _block_count(state_dict: dict) -> int:
    return len({key[len(_BLOCKS):].split(".")[0] for key in state_dict if key.startswith(_BLOCKS)})


def open_clip_text_config(state_dict: dict, path: Path):
    """A ``CLIPTextConfig`` read off the tower's shapes: all its blocks but the last (SD 2's penultimate layer)."""
    from transformers import CLIPTextConfig

    blocks = _block_count(state_dict)
    if blocks < 2:
        raise CheckpointError(f"{path}: the text tower ({_BLOCKS}*) has {blocks} blocks; SD 2 reads the "
                              f"penultimate one, so it needs at least 2")
    vocab, width = state_dict[OPEN_CLIP_PREFIX + "token_embedding.weight"].shape
    return CLIPTextConfig(
        vocab_size=int(vocab), hidden_size=int(width), num_hidden_layers=blocks - 1,
        intermediate_size=int(state_dict[_BLOCKS + "0.mlp.c_fc.weight"].shape[0]),
        num_attention_heads=max(1, int(width) // _HEAD_WIDTH),
        max_position_embeddings=int(state_dict[OPEN_CLIP_PREFIX + "positional_embedding"].shape[0]),
        hidden_act="gelu", layer_norm_eps=1e-5, projection_dim=int(width),
        bos_token_id=int(vocab) - 2, eos_token_id=int(vocab) - 1, pad_token_id=0)


def text_encoder_from_checkpoint(state_dict: dict, path: Path):
    """The checkpoint's OpenCLIP text tower as SD 2's ``CLIPTextModel`` (fp32 as stored; nothing downloaded).

    Raises ``CheckpointError`` naming the keys when the tower is incomplete or shaped otherwise.
    """
    from accelerate import init_empty_weights
    from diffusers.loaders.single_file_utils import convert_open_clip_checkpoint
    from transformers import CLIPTextModel

    config = open_clip_text_config(state_dict, path)
    last = f"{_BLOCKS}{config.num_hidden_layers}."
    tower = {key: value for key, value in state_dict.items()
             if key.startswith(OPEN_CLIP_PREFIX) and not key.startswith(last)}
    with init_empty_weights():
        model = CLIPTextModel(config)
    converted = convert_open_clip_checkpoint(model, tower, prefix=OPEN_CLIP_PREFIX)
    converted.pop("text_projection.weight", None)  # the pooled projection: SD 2 conditions on the hidden states
    if not hasattr(model, "text_model"):  # transformers >= 5.6 flattened CLIPTextModel
        converted = {key.removeprefix("text_model."): value for key, value in converted.items()}
    expected = model.state_dict()
    missing = sorted(set(expected) - set(converted))
    wrong = [f"{key} {tuple(converted[key].shape)} vs {tuple(value.shape)}" for key, value in expected.items()
             if key in converted and converted[key].shape != value.shape]
    if missing or wrong:
        detail = "; ".join(filter(None, [f"missing {', '.join(missing[:4])}" if missing else "",
                                          f"shape mismatches {'; '.join(wrong[:3])}" if wrong else ""]))
        raise CheckpointError(f"{path}: its text tower ({OPEN_CLIP_PREFIX}*) does not convert to SD 2's text "
                              f"encoder ({detail}); pass diffusion.text_encoder=FOLDER with text_encoder/ and "
                              f"tokenizer/ instead")
    model.load_state_dict({key: value.to(torch.float32) if value.is_floating_point() else value
                           for key, value in converted.items() if key in expected}, strict=True, assign=True)
    return model.eval()


def sd2_tokenizer(folder: Path):
    """SD 2's tokenizer from a folder holding ``tokenizer/`` (CLIP BPE vocab): 77 tokens, padded with "!" (id 0)."""
    from transformers import CLIPTokenizer

    tokenizer = CLIPTokenizer.from_pretrained(folder, subfolder="tokenizer", local_files_only=True,
                                              pad_token=SD2_PAD_TOKEN)
    if tokenizer.pad_token_id != 0:
        raise CheckpointError(f"{folder}/tokenizer: {SD2_PAD_TOKEN!r} has id {tokenizer.pad_token_id}, not 0: it is "
                              f"not CLIP's BPE vocabulary (SD 2 pads with id 0)")
    return tokenizer
