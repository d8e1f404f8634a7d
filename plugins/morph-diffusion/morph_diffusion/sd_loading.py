"""Load a Stable Diffusion 1.x pipeline from a Hub id, a diffusers folder or a single-file checkpoint.

Single files (civitai-style ``.safetensors`` / ``.ckpt``, e.g. merged community models) are
full LDM checkpoints; ``from_single_file`` needs the component configs, which offline must come
from a local diffusers folder (``diffusion.config``) or the cached SD1.5 repository. Before
diffusers sees a file its keys are checked, so a LoRA or an MVDream checkpoint passed by mistake
gets a message naming its keys and the right plugin.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from morph.errors import CheckpointError

from .file_checks import check_json_files, check_weight_file, torch_load_problem
from .ldm_layout import CLIP_PREFIX, UNET_PREFIX, VAE_PREFIX
from .runtime import quiet_loading
from .weights import Missing, WeightSource, locate, locate_first, raise_missing

__all__ = ["SD15_REPO", "SD15_REMOVED", "sd15_weight_sources", "SD15_FILES", "SD15_CONFIG_FILES", "load_sd_pipeline",
           "locate_sd_weights", "read_checkpoint",
           "checkpoint_shapes"]

SD15_REPO = "stable-diffusion-v1-5/stable-diffusion-v1-5"
SD15_CONFIG_FILES = ("model_index.json", "scheduler/scheduler_config.json", "tokenizer/*", "text_encoder/config.json",
                     "unet/config.json", "vae/config.json")
SD15_FILES = SD15_CONFIG_FILES + ("text_encoder/model.safetensors", "unet/diffusion_pytorch_model.safetensors",
                                  "vae/diffusion_pytorch_model.safetensors")
#: Runway's repository, removed from the Hub in 2024 (docs/guides/weights.md): a cached copy still serves
SD15_REMOVED = "runwayml/stable-diffusion-v1-5"
_SINGLE_FILE_SUFFIXES = (".safetensors", ".ckpt", ".pt", ".pth", ".bin")


def sd15_weight_sources(model: str) -> list[WeightSource]:
    """Where the SD 1.5 weights may come from, first choice first: ``model``, and for the default
    repository also a cached copy of the removed ``runwayml/stable-diffusion-v1-5``."""
    what = "Stable Diffusion 1.5 weights (a diffusers folder, Hub id or single-file checkpoint)"
    sources = [WeightSource(what, model, SD15_FILES, "diffusion.model", flag="--diffusion-path", origin=SD15_REPO)]
    if model in (SD15_REPO, SD15_REMOVED):
        other = SD15_REMOVED if model == SD15_REPO else SD15_REPO
        sources.append(WeightSource(what, other, SD15_FILES, "diffusion.model", flag="--diffusion-path",
                                    origin=SD15_REPO))
    return sources


def read_checkpoint(path: Path) -> dict[str, torch.Tensor]:
    """All tensors of a ``.safetensors`` or torch pickle (``weights_only``) file, unwrapping ``state_dict``."""
    if path.suffix == ".safetensors":
        from safetensors.torch import load_file

        check_weight_file(path)
        try:
            return load_file(str(path))
        except Exception as exc:  # noqa: BLE001 - a header that reads but tensors that do not (cut short)
            raise CheckpointError(f"{path} is damaged: its header reads but its tensors do not "
                                  f"({str(exc).splitlines()[0]}); download it again") from exc
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - pickles fail in many ways: say which one this is
        raise torch_load_problem(path, exc) from exc
    if isinstance(data, dict) and isinstance(data.get("state_dict"), dict):
        data = data["state_dict"]
    if not isinstance(data, dict):
        raise CheckpointError(f"{path} holds a {type(data).__name__}, not a state dict of tensors")
    return data


def checkpoint_shapes(path: Path) -> dict[str, tuple[int, ...]]:
    """Key -> shape of a checkpoint; a ``.safetensors`` header is read without loading tensors."""
    if path.suffix == ".safetensors":
        from safetensors import safe_open

        check_weight_file(path)
        with safe_open(str(path), framework="pt") as handle:
            return {key: tuple(handle.get_slice(key).get_shape()) for key in handle.keys()}
    return {key: tuple(value.shape) for key, value in read_checkpoint(path).items()}


def _check_sd1_checkpoint(path: Path, keys: list[str]) -> None:
    """Reject files that are not full SD1.x checkpoints, naming what they look like instead."""
    lora_keys = [key for key in keys if key.startswith(("lora_unet_", "lora_te_", "unet.", "text_encoder."))]
    if lora_keys:
        raise CheckpointError(f"{path} is a LoRA (keys such as {lora_keys[0]!r}), not a full checkpoint; "
                              f"use --diffusion lora with diffusion.loras=[{str(path)!r}]")
    if any(key.startswith(UNET_PREFIX + "camera_embed.") for key in keys):
        raise CheckpointError(f"{path} is an MVDream checkpoint (keys {UNET_PREFIX}camera_embed.*); "
                              f"use --diffusion mvdream")
    missing = [prefix + "*" for prefix in (UNET_PREFIX, VAE_PREFIX, CLIP_PREFIX)
               if not any(key.startswith(prefix) for key in keys)]
    if missing:
        raise CheckpointError(f"{path} is not a full Stable Diffusion 1.x checkpoint: it has no keys "
                              f"{', '.join(missing)} (first keys: {', '.join(keys[:3])})")


def _check_cross_attention(path: Path, shapes: dict, unet_config: dict) -> None:
    key = next((k for k in shapes if k.startswith(UNET_PREFIX) and k.endswith("attn2.to_k.weight")), None)
    if key is not None and shapes[key][1] != unet_config["cross_attention_dim"]:
        raise CheckpointError(
            f"{path}: {key} has shape {shapes[key]}, i.e. text width {shapes[key][1]}, "
            f"but the SD1.x config expects {unet_config['cross_attention_dim']} (an SD2.x or SDXL checkpoint?); "
            f"pass the matching diffusers folder as diffusion.config")


#: what to do about a damaged file in a downloaded model folder
_REFETCH = f"restore it from the model's download (e.g. `hf download {SD15_REPO}`) or pass another folder"


def _config_folder(config_value: str) -> Path | Missing:
    source = WeightSource("component configs for a single-file checkpoint", config_value or SD15_REPO,
                          SD15_CONFIG_FILES, "diffusion.config", origin=SD15_REPO)
    located = locate(source)
    if isinstance(located, Path) and located.is_dir():
        check_json_files(located, "the component-config folder", _REFETCH)
    return located


def locate_sd_weights(model: str, config: str = "") -> Path:
    """The local path of ``model`` (and, for a single file, its component configs), else ``WeightsNotFoundError``.

    Cheap (no weights are read): the session calls it before building the geometric prior, so
    a cold first run without weights fails at once.
    """
    sources = sd15_weight_sources(model)  # the default repository, then a cached copy of the removed one
    found = locate_first(sources) if len(sources) > 1 else locate(sources[0])
    if isinstance(found, list):
        first, *others = found
        found = Missing(first.source, first.reason + "".join(f"; also looked for {other.source.value}"
                                                             for other in others))
    located = found[0] if isinstance(found, tuple) else found
    if isinstance(located, Missing):
        raise_missing("sd15", [located])
    if located.is_file() and located.suffix in _SINGLE_FILE_SUFFIXES:
        check_weight_file(located)  # a damaged file is reported as such, before its configs are looked for
        folder = _config_folder(config)
        if isinstance(folder, Missing):
            raise_missing("sd15", [folder])
    return located


def _damaged_file(folder: Path, exc: BaseException) -> str:
    """The weight file an unpickling/safetensors error came from, when the traceback names one."""
    for frame in reversed(list(_frames(exc))):
        for value in frame.f_locals.values():
            if isinstance(value, (str, Path)) and str(value).startswith(str(folder)) and Path(value).is_file():
                return str(value)
    return ""


def _frames(exc: BaseException):
    tb = exc.__traceback__
    while tb is not None:
        yield tb.tb_frame
        tb = tb.tb_next


def load_sd_pipeline(model: str, config: str):
    """A ``StableDiffusionPipeline`` on the CPU from ``model`` (Hub id, folder or single file).

    Weights keep their stored dtype; the prior casts them when it moves them to its device.
    """
    import pickle

    from diffusers import StableDiffusionPipeline

    located = locate_sd_weights(model, config)
    kwargs = dict(safety_checker=None, feature_extractor=None, requires_safety_checker=False,
                  local_files_only=True)
    if located.is_file():
        return _load_single_file(located, config, kwargs)
    if not (located / "model_index.json").is_file():
        raise CheckpointError(f"{located} is not a diffusers pipeline folder (no model_index.json); pass a "
                              f"folder with model_index.json, unet/, vae/, text_encoder/, tokenizer/, scheduler/ "
                              f"or a single-file checkpoint ({', '.join(_SINGLE_FILE_SUFFIXES)})")
    check_json_files(located, "the diffusers folder", _REFETCH)
    with quiet_loading():
        try:
            return StableDiffusionPipeline.from_pretrained(str(located), **kwargs)
        except (OSError, ValueError, RuntimeError, EOFError, pickle.UnpicklingError, TypeError, KeyError,
                AttributeError) as exc:
            damaged = _damaged_file(located, exc)
            where = f" ({damaged} is damaged or not a weight file: download it again)" if damaged else ""
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:300]
            raise CheckpointError(f"cannot load the diffusers folder {located}{where}: {type(exc).__name__}: "
                                  f"{first}") from exc


def _load_single_file(path: Path, config: str, kwargs: dict):
    from diffusers import StableDiffusionPipeline

    if path.suffix not in _SINGLE_FILE_SUFFIXES:
        raise CheckpointError(f"{path} is not a checkpoint file ({', '.join(_SINGLE_FILE_SUFFIXES)})")
    shapes = checkpoint_shapes(path)
    _check_sd1_checkpoint(path, list(shapes))
    folder = _config_folder(config)
    if isinstance(folder, Missing):
        raise_missing("sd15", [folder])
    unet_config = json.loads((folder / "unet" / "config.json").read_text())
    _check_cross_attention(path, shapes, unet_config)
    with quiet_loading():
        try:
            pipeline = StableDiffusionPipeline.from_single_file(str(path), config=str(folder), **kwargs)
        except (OSError, ValueError, RuntimeError, KeyError) as exc:
            raise CheckpointError(f"cannot load the single-file checkpoint {path} with configs from {folder}: "
                                  f"{type(exc).__name__}: {str(exc)[:300]}") from exc
    empty = [name for component in ("unet", "vae", "text_encoder")
             for name, param in getattr(pipeline, component).named_parameters() if param.is_meta]
    if empty:
        raise CheckpointError(f"{path} lacks weights for {len(empty)} parameters, e.g. {', '.join(empty[:5])}")
    return pipeline
