"""Cheap checks of weight files and folders before diffusers or torch read them.

diffusers and transformers report a damaged file with whatever their parsing code happens to
raise (a ``model_index.json`` holding a list is ``TypeError: pop expected at most 1 argument``;
a truncated ``.pt`` is miniz's "failed finding central directory"). These checks look at the
files first and say which one is damaged and what to do, as a ``CheckpointError``:

* every ``*.json`` of a diffusers/transformers folder (top level and one folder down:
  ``model_index.json``, ``unet/config.json``, ``tokenizer/vocab.json``, …) must hold a JSON object;
* a ``.safetensors`` file must have a readable header (read without loading tensors);
* a torch file must be a complete zip archive (torch's format since 1.6: a cut download loses
  the central directory at its end) or a legacy pickle.
"""

from __future__ import annotations

import json
import pickle
import zipfile
from pathlib import Path

from morph.errors import CheckpointError

__all__ = ["check_json_files", "check_weight_file", "check_given_checkpoint", "torch_load_problem"]

_PICKLE_PROTOCOL = 0x80  # first byte of a pickle of protocol 2 or later (torch's legacy format)


def check_json_files(folder: Path, what: str, fix: str) -> None:
    """Raise ``CheckpointError`` naming the first JSON file in ``folder`` (or a subfolder) that is not an object.

    ``what``: how the message names the folder ("the diffusers folder"); ``fix``: what to do.
    """
    for path in sorted([*folder.glob("*.json"), *folder.glob("*/*.json")]):
        try:
            value = json.loads(path.read_text(encoding="utf-8"))
        except (ValueError, UnicodeDecodeError) as exc:
            raise CheckpointError(f"{path} in {what} {folder} is not valid JSON ({str(exc).splitlines()[0]}); "
                                  f"{fix}") from exc
        if not isinstance(value, dict):
            raise CheckpointError(f"{path} in {what} {folder} holds a JSON {type(value).__name__}, not an object "
                                  f"of settings; {fix}")


def _is_legacy_pickle(path: Path) -> bool:
    with open(path, "rb") as handle:
        return handle.read(1) == bytes([_PICKLE_PROTOCOL])


def check_weight_file(path: Path, origin: str = "") -> None:
    """Raise ``CheckpointError`` when ``path`` (``.safetensors`` or a torch file) is damaged or cut short.

    Reads only the safetensors header or the zip directory, never the tensors. ``origin``: where
    the file comes from, named in the fix (e.g. "from https://huggingface.co/MVDream/MVDream").
    """
    again = f"download it again {origin}".rstrip()
    size = path.stat().st_size
    if path.suffix == ".safetensors":
        from safetensors import safe_open

        try:
            with safe_open(str(path), framework="pt") as handle:
                handle.keys()
        except Exception as exc:  # noqa: BLE001 - safetensors raises its own error type, and OSError
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise CheckpointError(f"{path} ({size} bytes) is not a readable .safetensors file ({first}): it is "
                                  f"damaged, cut short or not safetensors; {again}") from exc
        return
    if zipfile.is_zipfile(path) or _is_legacy_pickle(path):
        return
    raise CheckpointError(f"{path} ({size} bytes) is not a complete torch checkpoint (no zip directory at its end: "
                          f"a download cut short, or another kind of file); {again}")


def check_given_checkpoint(model, origin: str = "") -> None:
    """``check_weight_file`` of the checkpoint the user named (``--diffusion-path FILE``), if it is a file.

    Called before the other weights (the text encoder) are looked for: a damaged file the user gave
    is the first thing to fix, not hidden behind "the text encoder is missing" (whose fix, a
    download, would not help). ``model``: a path, or anything else (a Missing record) to skip.
    """
    if isinstance(model, Path) and model.is_file():
        check_weight_file(model, origin)


def torch_load_problem(path: Path, exc: BaseException) -> CheckpointError:
    """What ``torch.load(path, weights_only=True)`` failing with ``exc`` means for the user."""
    if isinstance(exc, pickle.UnpicklingError) and (zipfile.is_zipfile(path) or _is_legacy_pickle(path)):
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
        return CheckpointError(f"{path} holds Python objects besides tensors, which morph does not unpickle "
                               f"(weights_only: a pickle can run code) ({first}); convert it to .safetensors "
                               f"with a tool you trust, or use the publisher's .safetensors file")
    try:
        check_weight_file(path)
    except CheckpointError as damaged:
        return damaged
    first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
    return CheckpointError(f"{path} cannot be read as a torch checkpoint ({type(exc).__name__}: {first}); "
                           f"download it again")
