"""The exported CLIP folder: two ONNX towers, a tokenizer and ``clip.json``; reading and validating it.

``morph metric export-clip`` writes the folder, ``mvclip`` reads it. The ONNX towers contain
neither the logit scale nor the preprocessing, so both live in ``clip.json`` beside them:

    clip.json          format, logit_scale (= exp of the checkpoint's parameter), embed_dim,
                       preprocessing constants, tower file names and tensor names, text context
                       length and pad id, the export check's measured differences
    image_tower.onnx   pixel_values [B, 3, S, S] float32 -> image_embeds [B, D] (projected, unnormalised)
    text_tower.onnx    input_ids, attention_mask [B, L] int64 -> text_embeds [B, D] (projected, unnormalised)
    tokenizer.json     a ``tokenizers`` tokenizer (BOS/EOS added by its post-processor)

Only numpy and the standard library are imported here so that scoring never needs torch.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from morph.errors import CheckpointError, WeightsNotFoundError

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "MANIFEST",
    "IMAGE_TOWER",
    "TEXT_TOWER",
    "TOKENIZER",
    "Preprocessing",
    "ClipFolder",
    "read_clip_folder",
    "export_hint",
]

FORMAT = "morph-clip-onnx"
FORMAT_VERSION = 1
MANIFEST = "clip.json"
IMAGE_TOWER = "image_tower.onnx"
TEXT_TOWER = "text_tower.onnx"
TOKENIZER = "tokenizer.json"

#: names of the towers' tensors; a tower is recognised by them (a swapped file is caught)
IMAGE_INPUTS = ("pixel_values",)
IMAGE_OUTPUT = "image_embeds"
TEXT_INPUTS = ("input_ids", "attention_mask")
TEXT_OUTPUT = "text_embeds"


def export_hint(folder: Path) -> str:
    return (f"run `morph metric export-clip openai/clip-vit-base-patch32 {folder}` with network "
            f"access (or pass a local Hugging Face CLIP folder as SRC), or set metric.model to an "
            f"exported folder (`morph score --model FOLDER`)")


@dataclass(frozen=True)
class Preprocessing:
    """CLIP image preprocessing: resize shortest side (bicubic), centre crop, scale, normalise.

    ``mean``/``std`` are per RGB channel on the [0, 1] scale; ``resample`` is a PIL filter name.
    """

    shortest_edge: int
    crop_height: int
    crop_width: int
    mean: tuple[float, float, float]
    std: tuple[float, float, float]
    resample: str = "bicubic"

    def as_dict(self) -> dict:
        return {"shortest_edge": self.shortest_edge, "crop_size": [self.crop_height, self.crop_width],
                "mean": list(self.mean), "std": list(self.std), "resample": self.resample}

    @classmethod
    def from_dict(cls, data: dict) -> "Preprocessing":
        height, width = data["crop_size"]
        return cls(int(data["shortest_edge"]), int(height), int(width),
                   tuple(float(m) for m in data["mean"]), tuple(float(s) for s in data["std"]),
                   str(data.get("resample", "bicubic")))


@dataclass(frozen=True)
class ClipFolder:
    """A validated exported-CLIP folder (paths exist, manifest complete)."""

    path: Path
    logit_scale: float
    embed_dim: int
    context_length: int
    pad_token_id: int
    preprocessing: Preprocessing
    source: str
    manifest: dict

    @property
    def image_tower(self) -> Path:
        return self.path / self.manifest["image_tower"]["file"]

    @property
    def text_tower(self) -> Path:
        return self.path / self.manifest["text_tower"]["file"]

    @property
    def tokenizer(self) -> Path:
        return self.path / self.manifest["tokenizer"]


def read_clip_folder(path: str | Path) -> ClipFolder:
    """Read and check ``clip.json`` and the files it names; raise with the fix when anything is off."""
    folder = Path(path).expanduser()
    manifest_path = folder / MANIFEST
    if not folder.is_dir():
        raise WeightsNotFoundError(f"no exported CLIP model at {folder} (folder missing); {export_hint(folder)}")
    if not manifest_path.is_file():
        raise WeightsNotFoundError(
            f"{folder} is not an exported CLIP folder: {MANIFEST} is missing; {export_hint(folder)}")
    try:
        manifest = json.loads(manifest_path.read_text())
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"cannot read {manifest_path}: {exc}; re-export with "
                              f"`morph metric export-clip SRC {folder} --overwrite`") from exc
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise CheckpointError(f"{manifest_path} is not a {FORMAT} manifest (format="
                              f"{manifest.get('format') if isinstance(manifest, dict) else None!r}); "
                              f"{export_hint(folder)}")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"{manifest_path} has format_version {manifest.get('format_version')!r}, this "
                              f"morph-metrics reads {FORMAT_VERSION}; re-export with `morph metric export-clip`")
    try:
        clip = ClipFolder(
            path=folder,
            logit_scale=float(manifest["logit_scale"]),
            embed_dim=int(manifest["embed_dim"]),
            context_length=int(manifest["text_tower"]["context_length"]),
            pad_token_id=int(manifest["text_tower"]["pad_token_id"]),
            preprocessing=Preprocessing.from_dict(manifest["preprocessing"]),
            source=str(manifest.get("source", "")),
            manifest=manifest,
        )
        files = {"image tower": clip.image_tower, "text tower": clip.text_tower, "tokenizer": clip.tokenizer}
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{manifest_path} lacks or mangles the entry {exc}; re-export with "
                              f"`morph metric export-clip SRC {folder} --overwrite`") from exc
    for what, file in files.items():
        if not file.is_file():
            raise WeightsNotFoundError(f"{folder}: the {what} file {file.name} named in {MANIFEST} is missing; "
                                       f"re-export with `morph metric export-clip SRC {folder} --overwrite`")
    return clip
