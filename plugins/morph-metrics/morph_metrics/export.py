"""Export a Hugging Face CLIP model to the folder ``mvclip`` reads (torch and transformers needed here only).

    export_clip("openai/clip-vit-base-patch32", "~/.cache/morph/clip/vit-b-32")

Both towers go to ONNX (opset 17, torch's ``torch.export``-based exporter, weights inside the
file) with dynamic batch and sequence axes. Before anything is written the export is checked:
onnxruntime and torch must agree within ``tolerance`` on random images and on token sequences
of several lengths with padding, and the ``tokenizers`` tokenizer must give the ids transformers
gives. Everything is built in a temporary folder that is renamed into place only when it passed,
so a failed export leaves nothing behind. The logit scale (exp of the checkpoint's parameter)
and the image processor's constants are stored in ``clip.json`` since the towers contain neither.
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import os
import warnings
from pathlib import Path
from typing import Callable

import numpy as np

from morph.atomic import write_json
from morph.errors import CheckpointError, OutputExistsError, WeightsNotFoundError
from morph.owned_folder import FolderKind, check_replaceable, replace_folder

from .folder import (FORMAT, FORMAT_VERSION, IMAGE_INPUTS, IMAGE_OUTPUT, IMAGE_TOWER, MANIFEST,
                     TEXT_INPUTS, TEXT_OUTPUT, TEXT_TOWER, TOKENIZER, Preprocessing)
from .folder import read_clip_folder
from .towers import ClipTowers

__all__ = ["export_clip", "OPSET", "DEFAULT_TOLERANCE"]

OPSET = 17
DEFAULT_TOLERANCE = 1e-5
# OpenAI's CLIP statistics, used when the source has no image processor config
OPENAI_CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
OPENAI_CLIP_STD = (0.26862954, 0.26130258, 0.27577711)
_PIL_FILTERS = {0: "nearest", 1: "lanczos", 2: "bilinear", 3: "bicubic"}
#: what ``--overwrite`` may replace: a folder this exporter wrote, holding only its files
_FOLDER = FolderKind("clip-onnx", (IMAGE_TOWER, TEXT_TOWER, TOKENIZER, MANIFEST, "*.onnx.data"),
                     legacy_proof=MANIFEST, what="CLIP ONNX folder")
_CHECK_PROMPTS = ("a photo of a cat", "an old sea captain, shaved head, wearing a tank top", "x")


def _load(src: str, local: bool):
    from transformers import AutoTokenizer, CLIPModel

    where = f"folder {src}" if local else f"Hub id {src!r}"
    try:
        model = CLIPModel.from_pretrained(src, local_files_only=local).float().eval()
        tokenizer = AutoTokenizer.from_pretrained(src, local_files_only=local)
    except OSError as exc:
        hint = ("check that it holds config.json, the weights and tokenizer files (save_pretrained output)"
                if local else "run with network access once (HF_HUB_OFFLINE must be unset) or pass a local folder")
        raise WeightsNotFoundError(f"cannot load a CLIP model from the {where}: {exc}; {hint}") from exc
    except (ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(f"the {where} is not a CLIP model (CLIPModel with a text and a vision "
                              f"tower): {exc}") from exc
    if getattr(tokenizer, "backend_tokenizer", None) is None:
        raise CheckpointError(f"the tokenizer of the {where} has no `tokenizers` backend (tokenizer.json); "
                              f"mvclip tokenises with the `tokenizers` package")
    return model, tokenizer


def _preprocessing(src: str, local: bool, image_size: int) -> Preprocessing:
    """Constants from the source's image processor config, else OpenAI CLIP's for ``image_size``."""
    from transformers.image_processing_base import ImageProcessingMixin

    try:
        config, _ = ImageProcessingMixin.get_image_processor_dict(src, local_files_only=local)
    except (OSError, ValueError):
        config = {}
    size = config.get("size", image_size)
    shortest = size if isinstance(size, int) else size.get("shortest_edge")
    crop = config.get("crop_size", image_size)
    crop_h, crop_w = (crop, crop) if isinstance(crop, int) else (crop.get("height"), crop.get("width"))
    if shortest is None or crop_h is None or not config.get("do_resize", True) or not config.get("do_center_crop", True):
        raise CheckpointError(f"the image processor of {src} does not resize the shortest edge and centre-crop "
                              f"(size={size!r}, crop_size={crop!r}); mvclip implements only CLIP's preprocessing")
    if (crop_h, crop_w) != (image_size, image_size):
        raise CheckpointError(f"the image processor of {src} crops to {crop_h}x{crop_w} but the vision tower "
                              f"takes {image_size}x{image_size} images")
    if not math.isclose(float(config.get("rescale_factor", 1 / 255)), 1 / 255, rel_tol=1e-6):
        raise CheckpointError(f"the image processor of {src} rescales by {config['rescale_factor']}, not 1/255")
    return Preprocessing(int(shortest), int(crop_h), int(crop_w),
                         tuple(float(m) for m in config.get("image_mean", OPENAI_CLIP_MEAN)),
                         tuple(float(s) for s in config.get("image_std", OPENAI_CLIP_STD)),
                         _PIL_FILTERS.get(int(config.get("resample", 3)), "bicubic"))


def _towers(model):
    import torch

    class ImageTower(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.clip = model

        def forward(self, pixel_values):
            # transformers 5 returns an output object; the projected embedding is its pooler_output
            return self.clip.get_image_features(pixel_values=pixel_values).pooler_output

    class TextTower(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.clip = model

        def forward(self, input_ids, attention_mask):
            return self.clip.get_text_features(input_ids=input_ids, attention_mask=attention_mask).pooler_output

    return ImageTower().eval(), TextTower().eval()


@contextlib.contextmanager
def _quiet_exporter():
    """The exporter reports progress on stdout and logs/warns about its own internals (missing
    torchvision ops, opset down-conversion); keep all of it off the command's output."""
    loggers = [logging.getLogger(name) for name in ("torch.onnx", "onnxscript")]
    levels = [logger.level for logger in loggers]
    try:
        for logger in loggers:
            logger.setLevel(logging.ERROR)
        with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            warnings.simplefilter("ignore", FutureWarning)
            yield
    finally:
        for logger, level in zip(loggers, levels):
            logger.setLevel(level)


def _export_onnx(module, args: tuple, path: Path, input_names, output: str, dynamic_shapes: dict) -> None:
    import torch

    with _quiet_exporter():
        torch.onnx.export(module, args, str(path), input_names=list(input_names), output_names=[output],
                          opset_version=OPSET, dynamo=True, external_data=False, dynamic_shapes=dynamic_shapes)


def _token_batch(tokenizer, config, generator: np.random.Generator, lengths: list[int]):
    """Random id sequences shaped like real prompts (BOS … EOS, then padding) plus real prompts."""
    bos, eos = tokenizer.bos_token_id, tokenizer.eos_token_id
    pad = tokenizer.pad_token_id if tokenizer.pad_token_id is not None else eos
    high = min(i for i in (bos, eos, config.vocab_size) if i is not None)
    rows = [[bos, *generator.integers(0, high, n - 2).tolist(), eos] for n in lengths]
    rows += [tokenizer(p, truncation=True, max_length=config.max_position_embeddings)["input_ids"]
             for p in _CHECK_PROMPTS]
    length = max(len(r) for r in rows)
    input_ids = np.full((len(rows), length), pad, dtype=np.int64)
    attention_mask = np.zeros_like(input_ids)
    for i, row in enumerate(rows):
        input_ids[i, :len(row)], attention_mask[i, :len(row)] = row, 1
    return input_ids, attention_mask


def _max_difference(onnx_out: np.ndarray, torch_out: np.ndarray) -> float:
    return float(np.abs(onnx_out.astype(np.float64) - torch_out.astype(np.float64)).max())


def _check(folder: Path, image_tower, text_tower, tokenizer, model, tolerance: float) -> dict:
    """onnxruntime vs torch on inputs unlike the export examples (other batch sizes and lengths)."""
    import torch

    clip = read_clip_folder(folder)
    towers = ClipTowers(clip, ["CPUExecutionProvider"])
    generator = np.random.default_rng(0)
    size = clip.preprocessing.crop_height
    pixels = generator.standard_normal((3, 3, size, size)).astype(np.float32)
    context = model.config.text_config.max_position_embeddings
    input_ids, attention_mask = _token_batch(tokenizer, model.config.text_config, generator,
                                             [2, min(9, context), context])
    with torch.no_grad():
        torch_image = image_tower(torch.from_numpy(pixels)).numpy()
        torch_text = text_tower(torch.from_numpy(input_ids), torch.from_numpy(attention_mask)).numpy()
    image_diff = _max_difference(towers.image_embeds(pixels), torch_image)
    (onnx_text,) = towers.text_session.run([TEXT_OUTPUT], {"input_ids": input_ids, "attention_mask": attention_mask})
    text_diff = _max_difference(onnx_text, torch_text)
    for what, diff in (("image", image_diff), ("text", text_diff)):
        if not diff <= tolerance:
            raise CheckpointError(f"the ONNX {what} tower differs from torch by {diff:.3g} (> {tolerance:g}) on "
                                  f"random inputs; nothing was written. Try another torch/onnxruntime version")
    ids_hf = [tokenizer(p, verbose=False)["input_ids"] for p in _CHECK_PROMPTS]
    ids_tokenizers = [list(e.ids) for e in towers.tokenizer.encode_batch(list(_CHECK_PROMPTS))]
    if ids_hf != ids_tokenizers:
        raise CheckpointError("the saved tokenizer.json tokenises differently from transformers' tokenizer "
                              f"({ids_tokenizers[0]} vs {ids_hf[0]}); nothing was written")
    return {"image_max_abs_difference": image_diff, "text_max_abs_difference": text_diff, "tolerance": tolerance}


def export_clip(src: str, out: str | os.PathLike, overwrite: bool = False, tolerance: float = DEFAULT_TOLERANCE,
                progress: Callable[[str], None] | None = None) -> dict:
    """Export ``src`` (a local Hugging Face CLIP folder, or a Hub id) to the mvclip folder ``out``.

    Returns the manifest written to ``out/clip.json``. Raises ``WeightsNotFoundError`` when the
    source cannot be found, ``CheckpointError`` when it is not CLIP or the export check fails,
    ``OutputExistsError`` when ``out`` exists and ``overwrite`` is False, ``FolderInUseError``
    when another morph command writes ``out`` (claimed before the model loads).
    """
    from morph.owned_folder import claim_folder

    target = Path(out).expanduser()
    if target.exists() and not target.is_dir():
        check_replaceable(target, _FOLDER)  # a file: refused before a lock is tried inside it
    with claim_folder(target, "morph metric export-clip") as claim:
        if claim.existed() and not overwrite:  # before the model loads
            raise OutputExistsError(f"output folder {target} exists; pass --overwrite to replace it or choose "
                                    f"another")
        check_replaceable(target, _FOLDER)
        return _export_clip(src, target, overwrite, tolerance, progress)


def _export_clip(src: str, target: Path, overwrite: bool, tolerance: float,
                 progress: Callable[[str], None] | None) -> dict:
    import torch
    import transformers

    say = progress or (lambda message: None)
    path = Path(src).expanduser()
    local = path.is_dir()
    if not local and (path.exists() or src.startswith((".", "/", "~")) or src.count("/") > 1):
        raise WeightsNotFoundError(f"CLIP source {src!r} is neither a model folder nor a Hub id (owner/name); "
                                   f"pass a folder written by save_pretrained or e.g. openai/clip-vit-base-patch32")
    source = str(path.resolve()) if local else src
    say(f"loading {source}")
    model, tokenizer = _load(str(path) if local else src, local)
    text_config, vision_config = model.config.text_config, model.config.vision_config
    preprocessing = _preprocessing(str(path) if local else src, local, int(vision_config.image_size))
    image_tower, text_tower = _towers(model)
    generator = torch.Generator().manual_seed(0)
    size = preprocessing.crop_height
    example_pixels = torch.randn(2, 3, size, size, generator=generator)
    example_length = min(8, text_config.max_position_embeddings)
    example_ids = torch.randint(0, text_config.vocab_size, (2, example_length), generator=generator)
    batch = torch.export.Dim("batch", min=1, max=4096)
    sequence = torch.export.Dim("sequence", min=2, max=text_config.max_position_embeddings)
    with replace_folder(target, _FOLDER, overwrite=overwrite) as tmp:
        say("exporting the image tower")
        _export_onnx(image_tower, (example_pixels,), tmp / IMAGE_TOWER, IMAGE_INPUTS, IMAGE_OUTPUT,
                     {"pixel_values": {0: batch}})
        say("exporting the text tower")
        _export_onnx(text_tower, (example_ids, torch.ones_like(example_ids)), tmp / TEXT_TOWER, TEXT_INPUTS,
                     TEXT_OUTPUT, {"input_ids": {0: batch, 1: sequence}, "attention_mask": {0: batch, 1: sequence}})
        tokenizer.backend_tokenizer.save(str(tmp / TOKENIZER))
        pad = tokenizer.pad_token_id if tokenizer.pad_token_id is not None else tokenizer.eos_token_id
        manifest = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "source": source,
            "logit_scale": float(model.logit_scale.detach().exp()),
            "logit_scale_parameter": float(model.logit_scale.detach()),
            "embed_dim": int(model.config.projection_dim),
            "preprocessing": preprocessing.as_dict(),
            "image_tower": {"file": IMAGE_TOWER, "inputs": list(IMAGE_INPUTS), "output": IMAGE_OUTPUT,
                            "image_size": int(vision_config.image_size)},
            "text_tower": {"file": TEXT_TOWER, "inputs": list(TEXT_INPUTS), "output": TEXT_OUTPUT,
                           "context_length": int(text_config.max_position_embeddings), "pad_token_id": int(pad)},
            "tokenizer": TOKENIZER,
            "opset": OPSET,
            "exported_with": {"torch": torch.__version__, "transformers": transformers.__version__},
        }
        write_json(tmp / MANIFEST, manifest)
        say("checking onnxruntime against torch")
        manifest["export_check"] = _check(tmp, image_tower, text_tower, tokenizer, model, tolerance)
        write_json(tmp / MANIFEST, manifest)
    return manifest
