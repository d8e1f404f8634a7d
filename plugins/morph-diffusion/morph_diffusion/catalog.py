"""The default weights of sd15, lora and mvdream as ``morph weights list|fetch`` and ``morph doctor`` show them.

One :class:`morph.weight_sources.DefaultSource` per part (hook ``morph_weight_sources``). Status
is offline (a configured path, else the Hugging Face cache, in the order the prior itself looks:
:mod:`~morph_diffusion.mvdream_sources`); fetch downloads through ``huggingface_hub``
(``hf_hub_download`` / ``snapshot_download``: resumable, with progress bars) into its cache,
trying the sources in order. Nothing is loaded; the priors' modules are imported for their defaults.
"""

from __future__ import annotations

from pathlib import Path

from morph.errors import WeightsNotFoundError
from morph.weight_sources import DefaultSource, Fetched, SourceStatus

from .mvdream_sources import (CHECKPOINT_TOWER, REMOVED_SD21_REPO, TEXT_ENCODER_FILES, TOKENIZER_FILES,
                              text_encoder_sources, tokenizer_sources)
from .weights import REMOVED_REPOS, WeightSource, is_hub_id, locate

__all__ = ["diffusion_sources"]

_MVDREAM_LICENCE = "CreativeML OpenRAIL-M"
_SD2_LICENCE = "CreativeML OpenRAIL++-M"
_SD15_LICENCE = "CreativeML OpenRAIL-M"


def _hub_cache() -> str:
    from huggingface_hub import constants

    return str(constants.HF_HUB_CACHE)


def _status(sources: list[WeightSource]) -> SourceStatus:
    """The first source on disk or in the cache (never downloads); else what was looked for."""
    looked = []
    for source in sources:
        found = locate(source, download=False)
        if isinstance(found, Path):
            where = f"{source.value} in the Hugging Face cache" if is_hub_id(source.value) else "configured path"
            absent = _absent(found, source)
            if not absent:
                return SourceStatus(True, f"{where}: {found}")
            looked.append(f"{source.value} (incomplete: no {', '.join(absent[:3])})")
            continue
        looked.append(source.value)
    return SourceStatus(False, f"not in the Hugging Face cache {_hub_cache()} (looked for {'; '.join(looked)})"
                        if all(is_hub_id(source.value) for source in sources) else f"{'; '.join(looked)} not found")


def _absent(found: Path, source: WeightSource) -> list[str]:
    """The needed files a found Hub snapshot lacks (a download cut short leaves some); none for a local path
    or a single file (what a local path holds is checked when the prior loads it)."""
    if found.is_file() or not is_hub_id(source.value):
        return []
    return [name for name in source.files if not any(found.glob(name))]


def _size(path: Path, files: tuple[str, ...]) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for pattern in files for p in path.glob(pattern) if p.is_file())


def _fetch(plugin: str, part: str, sources: list[WeightSource], size: str, instead: str) -> list[Fetched]:
    """Download the first source the Hub serves (all of a part's files), unless one is already present.

    Offline (``HF_HUB_OFFLINE=1``) with nothing present: one ``WeightsNotFoundError`` line naming
    the files, the repository, the size and the cache folder they would go to.
    """
    from huggingface_hub import constants

    for source in sources:
        found = locate(source, download=False)
        if isinstance(found, Path) and not _absent(found, source):
            return [Fetched(found, _size(found, source.files), f"{source.value} (already present)")]
    downloadable = [s for s in sources if is_hub_id(s.value) and s.value not in REMOVED_REPOS]
    if not downloadable:
        raise WeightsNotFoundError(f"{plugin} {part}: {'; '.join(s.value for s in sources)} not found and not a "
                                   f"Hub repository to download; fix the path, or pass {instead}")
    first = downloadable[0]
    if constants.HF_HUB_OFFLINE:
        raise WeightsNotFoundError(
            f"cannot download the {plugin} {part} while HF_HUB_OFFLINE=1: {', '.join(first.files)} ({size}) from "
            f"https://huggingface.co/{first.value} into {_hub_cache()}; unset HF_HUB_OFFLINE and run `morph weights "
            f"fetch {plugin}` with network access, or download them elsewhere and pass {instead}")
    reasons = []
    for source in downloadable:
        found = locate(source, download=True)
        if isinstance(found, Path):
            return [Fetched(found, _size(found, source.files), source.value)]
        reasons.append(f"{source.value}: {found.reason}")
    raise WeightsNotFoundError(f"cannot download the {plugin} {part}: {'; '.join(reasons)}; download "
                               f"{', '.join(first.files)} by hand and pass {instead}")


def _source(what: str, value: str, files, setting: str, flag: str = "", filename: str = "", origin: str = ""):
    return WeightSource(what, value, tuple(files), setting, flag=flag, filename=filename, origin=origin or value)


# -- sd15 / lora -----------------------------------------------------------------------------------

def _sd15(plugin: str, model: str) -> DefaultSource:
    from .sd_loading import SD15_FILES, SD15_REMOVED, SD15_REPO, sd15_weight_sources

    sources = sd15_weight_sources(model)
    instead = "--diffusion-path PATH (a diffusers folder or a single .safetensors/.ckpt checkpoint)"
    return DefaultSource(
        plugin=plugin, part="base model" if plugin == "lora" else "pipeline",
        model="Stable Diffusion 1.5 (diffusers layout: unet, vae, text_encoder, tokenizer, scheduler)",
        sources=tuple(s.value for s in sources), files=SD15_FILES, size="4.3 GB", licence=_SD15_LICENCE,
        looks_first=f"diffusion.model, else the Hugging Face cache ({SD15_REPO}, then a cached {SD15_REMOVED})",
        instead=instead, status=lambda: _status(sources),
        fetch=lambda: _fetch(plugin, "pipeline", sources, "4.3 GB", instead),
        note=f"{SD15_REMOVED} was removed in 2024; a cached copy of it still works")


# -- mvdream ---------------------------------------------------------------------------------------

def _mvdream_checkpoint(config) -> tuple[DefaultSource, list[WeightSource]]:
    from .mvdream import MVDREAM_REPO

    value, file = str(config.model), str(config.file)
    path = Path(value).expanduser()
    if path.is_dir() and not (path / file).is_file():
        sources = [_source("converted MVDream folder", value, ("unet/config.json", "vae/config.json"),
                           "diffusion.model", flag="--diffusion-path")]
    else:
        sources = [_source("MVDream checkpoint", str(path / file) if path.is_dir() else value, (file,),
                           "diffusion.model", flag="--diffusion-path", filename=file, origin=MVDREAM_REPO)]
    instead = "--diffusion-path PATH (the official .pt, a folder holding it, or a converted diffusers folder)"
    source = DefaultSource(
        plugin="mvdream", part="checkpoint", model="MVDream sd-v2.1-base-4view (UNet with cameras, VAE, "
                                                   "OpenCLIP ViT-H text tower)",
        sources=(value,), files=(file,), size="5.2 GB", licence=_MVDREAM_LICENCE,
        looks_first="diffusion.model, else the Hugging Face cache", instead=instead,
        status=lambda: _status(sources), fetch=lambda: _fetch("mvdream", "checkpoint", sources, "5.2 GB", instead))
    return source, sources


def _mvdream(config) -> list[DefaultSource]:
    checkpoint, checkpoint_sources = _mvdream_checkpoint(config)
    configured = str(config.text_encoder)
    instead = "diffusion.text_encoder=PATH (a folder with tokenizer/ and text_encoder/)"
    tokenizers = tokenizer_sources(configured)  # the order the prior itself follows
    order = tuple(s.value for s in tokenizers)
    removed = f"{REMOVED_SD21_REPO} (removed Nov. 2025) serves only from the cache"
    tokenizer = DefaultSource(
        plugin="mvdream", part="tokenizer", model="SD 2 CLIP BPE tokenizer (pads with '!', id 0)",
        sources=order, files=TOKENIZER_FILES, size="1.6 MB", licence=_SD2_LICENCE,
        looks_first="diffusion.text_encoder, else the Hugging Face cache in this order", instead=instead,
        status=lambda: _status(tokenizers),
        fetch=lambda: _fetch("mvdream", "tokenizer", tokenizers, "1.6 MB", instead),
        note="" if configured else removed)
    if configured:
        encoders = text_encoder_sources(configured)
        encoder = DefaultSource(
            plugin="mvdream", part="text encoder", model="SD 2.1-base text encoder (OpenCLIP ViT-H, penultimate "
                                                         "layer) from diffusion.text_encoder",
            sources=(configured,), files=TEXT_ENCODER_FILES, size="1.4 GB", licence=_SD2_LICENCE,
            looks_first="diffusion.text_encoder", instead=instead, status=lambda: _status(encoders),
            fetch=lambda: _fetch("mvdream", "text encoder", encoders, "1.4 GB", instead))
    else:
        encoder = DefaultSource(
            plugin="mvdream", part="text encoder", model="OpenCLIP ViT-H text tower, penultimate layer "
                                                         "(SD 2.1-base's text encoder)",
            sources=(CHECKPOINT_TOWER,) + tuple(s.value for s in text_encoder_sources()), files=TEXT_ENCODER_FILES,
            size="in the checkpoint", licence=_MVDREAM_LICENCE,
            looks_first="the checkpoint's cond_stage_model.model.*; a checkpoint without it: the tokenizer's order",
            instead=instead, status=lambda: _tower_status(checkpoint_sources), fetch=None,
            note="nothing to download for the official checkpoint")
    return [checkpoint, tokenizer, encoder]


def _tower_status(checkpoint_sources: list[WeightSource]) -> SourceStatus:
    state = _status(checkpoint_sources)
    if state.present:
        return SourceStatus(True, f"read from the checkpoint ({state.detail.split(': ', 1)[-1]})")
    return SourceStatus(False, "comes with the checkpoint, which is missing")


def diffusion_sources(config=None) -> list[DefaultSource]:
    """The default sources of every diffusion plugin here, or only of ``config.diffusion``'s plugin."""
    from .lora import LoRAPrior
    from .mvdream import MVDreamPrior
    from .sd15 import SD15Prior

    selected = str(config.diffusion.name) if config is not None and "diffusion" in config else None
    found = []
    for name, cls in (("sd15", SD15Prior), ("lora", LoRAPrior), ("mvdream", MVDreamPrior)):
        if selected is not None and selected != name:
            continue
        values = config.diffusion if selected is not None else cls.Config()
        found += _mvdream(values) if name == "mvdream" else [_sd15(name, str(values.model))]
    return found
