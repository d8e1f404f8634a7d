"""Verify that every tensor of a LoRA file reached the model.

diffusers reads kohya/civitai (``lora_unet_*``, ``lora_te_*``, ``lora_down``/``lora_up``/``alpha``)
and diffusers/peft (``unet.…lora_A``) files, but keys it cannot place are only logged (unexpected
keys) or silently skipped (e.g. a text-encoder LoRA whose attention lacks ``out_proj``). Names
change on the way (kohya → diffusers → peft), so instead of translating names this check matches
*values*: each low-rank matrix in the file must equal one of the adapter's loaded ``lora_A`` /
``lora_B`` weights (compared in the loaded dtype). Whatever is left over was dropped, and is
reported under the file's own key names.
"""

from __future__ import annotations

import re
from pathlib import Path

import torch

from morph.errors import CheckpointError

__all__ = ["LORA_MATRIX_MARKERS", "read_lora_file", "unloaded_keys", "check_lora_file"]

#: key fragments of the low-rank matrices (kohya, old diffusers, peft)
LORA_MATRIX_MARKERS = ("lora_down.", "lora_up.", "lora.down.", "lora.up.", "lora_A.", "lora_B.",
                       "_lora.down.", "_lora.up.")
_SCALARS = (".alpha", "dora_scale")
_TEXT_ATTENTION = re.compile(r"^(lora_te\d?_|text_encoder\.)(.*self_attn[._])(q_proj|k_proj|v_proj|out_proj)")


def read_lora_file(path: Path) -> dict[str, torch.Tensor]:
    """Tensors of a LoRA ``.safetensors`` file (the format every LoRA publisher uses)."""
    if path.suffix != ".safetensors":
        raise CheckpointError(f"LoRA {path}: only .safetensors LoRA files are read (got {path.suffix!r})")
    from safetensors.torch import load_file

    try:
        return load_file(str(path))
    except Exception as exc:  # noqa: BLE001 - a corrupt header surfaces as several error types
        raise CheckpointError(f"LoRA {path} is not a readable .safetensors file: {exc}") from exc


def check_lora_file(path: Path, tensors: dict[str, torch.Tensor]) -> None:
    """Reject files with keys that are neither low-rank matrices nor their scalars (LyCORIS, full weights…)."""
    foreign = [key for key in tensors
               if not any(marker in key for marker in LORA_MATRIX_MARKERS) and not key.endswith(_SCALARS)]
    if foreign:
        raise CheckpointError(f"LoRA {path} has {len(foreign)} keys that are not LoRA matrices, e.g. "
                              f"{', '.join(foreign[:4])}; LoCon/LoHa/LoKr (LyCORIS) and full checkpoints "
                              f"are not LoRAs (a full checkpoint goes in diffusion.model)")
    projections: dict[str, set[str]] = {}
    for key in tensors:
        match = _TEXT_ATTENTION.match(key)
        if match:
            projections.setdefault(match.group(1) + match.group(2), set()).add(match.group(3))
    lacking = sorted(layer for layer, found in projections.items() if "out_proj" not in found)
    if lacking:
        raise CheckpointError(f"LoRA {path}: the text-encoder attention layer(s) {', '.join(lacking[:3])} have "
                              f"q/k/v matrices but no out_proj; diffusers cannot place such a text-encoder LoRA "
                              f"(its keys would be dropped). Re-export the LoRA with out_proj, or without the "
                              f"text-encoder part")


def _flat_key(flat: torch.Tensor) -> tuple:
    return flat.numel(), float(flat[0]), float(flat[-1])


def unloaded_keys(tensors: dict[str, torch.Tensor], loaded: list[torch.Tensor]) -> list[str]:
    """Keys of the file's low-rank matrices that equal none of the ``loaded`` adapter weights.

    Compared flattened (a trainer may store a linear layer's matrix as a 1×1 convolution), after
    casting the file's values to the loaded dtype; candidates are bucketed by size and end values.
    """
    buckets: dict[tuple, list[torch.Tensor]] = {}
    for weight in loaded:
        flat = weight.detach().reshape(-1).cpu()
        if flat.numel():
            buckets.setdefault(_flat_key(flat), []).append(flat)
    dtype = loaded[0].dtype if loaded else torch.float32
    missing = []
    for key, value in tensors.items():
        if not any(marker in key for marker in LORA_MATRIX_MARKERS):
            continue
        flat = value.reshape(-1).to(dtype)
        if not flat.numel() or not any(torch.equal(flat, w) for w in buckets.get(_flat_key(flat), [])):
            missing.append(key)
    return missing
