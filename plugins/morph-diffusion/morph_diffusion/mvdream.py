"""``mvdream``: MVDream (SD2.1-base fine-tuned on 4 views of one object) on stock diffusers.

``model`` is the Hub repository ``MVDream/MVDream`` (file ``file``), a local official ``.pt``,
a folder holding it, or a converted diffusers folder (``unet/``, ``vae/``; written by
:meth:`MVDreamPrior.save_pretrained`). The official checkpoint is converted in memory
(``mvdream_checkpoint``), its OpenCLIP text tower included (``sd2_text``: OpenCLIP ViT-H/14
penultimate layer + final layer norm, [1, 77, 1024]); the tokenizer, and a text encoder for a
checkpoint without a tower, come from ``mvdream_sources``' stated order, or from
``text_encoder`` (Hub id or folder with ``tokenizer/`` and ``text_encoder/``) when it is set.
Which source served each part, with file hashes, is ``weight_sources`` (``plugins.lock.json``).
``unet_config`` (a diffusers UNet config.json) loads checkpoints of other
sizes. Batches are groups of 4 views of one object with their cameras
(:func:`morph_diffusion.cameras.mvdream_camera_input`); 256 px, i.e. 32² latents.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path

from diffusers import DDIMScheduler

from morph.errors import CheckpointError, RunError
from morph.types import Cameras

from .base import DiffusersConfig, DiffusersPrior
from .cameras import mvdream_camera_input
from .file_checks import check_given_checkpoint, check_json_files, check_weight_file
from .multiview import attach_multiview_attention
from .mvdream_checkpoint import check_mvdream_keys, convert_unet, convert_vae, load_unet_config
from .runtime import quiet_loading, resolve_device, resolve_dtype
from .sd_loading import read_checkpoint
from .mvdream_sources import (CHECKPOINT_TOWER, SD2_COMMUNITY_REPO, TEXT_ENCODER_FILES, TOKENIZER_FILES,
                              text_encoder_sources, tokenizer_sources)
from .sd2_text import has_text_tower, sd2_tokenizer, text_encoder_from_checkpoint
from .weights import Missing, WeightSource, locate, locate_first, raise_missing, weight_record

__all__ = ["MVDreamPrior", "MVDREAM_REPO", "MVDREAM_FILE", "mvdream_scheduler"]

MVDREAM_REPO = "MVDream/MVDream"
MVDREAM_FILE = "sd-v2.1-base-4view.pt"
_LOAD_ERRORS = (OSError, ValueError, RuntimeError, EOFError, pickle.UnpicklingError, TypeError, KeyError)


@dataclass(frozen=True)
class _TextParts:
    """Where the tokenizer and text encoder come from: (folder, source) or Missing; text encoder None =
    the checkpoint's own tower (or, if it has none, mvdream_sources' order, looked up at load)."""

    tokenizer: "tuple[Path, str] | Missing"
    text_encoder: "tuple[Path, str] | Missing | None"

    def missing(self) -> list[Missing]:
        return [part for part in (self.tokenizer, self.text_encoder) if isinstance(part, Missing)]

    def folders(self) -> list[tuple[Path, str]]:
        parts = {part[0] for part in (self.tokenizer, self.text_encoder) if isinstance(part, tuple)}
        return [(folder, "the text-encoder folder") for folder in sorted(parts)]


def _first(sources: list[WeightSource]) -> "tuple[Path, str] | Missing":
    """(folder, the source's name for the lock) of the first source found; else the first source's Missing,
    naming the others that were also looked for."""
    found = locate_first(sources)
    if isinstance(found, tuple):
        path, source = found
        return path, source.value if not Path(source.value).expanduser().exists() else f"folder {source.value}"
    first, *others = found
    if not others:
        return first
    return Missing(first.source, f"{first.reason}; also looked for: "
                                 f"{'; '.join(item.source.value for item in others)}")


def mvdream_scheduler() -> DDIMScheduler:
    """MVDream's training schedule: 1000 steps, linear in √β from 0.00085 to 0.012, ε-prediction."""
    return DDIMScheduler(num_train_timesteps=1000, beta_start=0.00085, beta_end=0.012,
                         beta_schedule="scaled_linear", prediction_type="epsilon", clip_sample=False,
                         set_alpha_to_one=False)


class MVDreamPrior(DiffusersPrior):
    name = "mvdream"
    api_version = 1
    description = "MVDream multi-view diffusion (4 views with cameras, official sd-v2.1-base-4view.pt)"
    num_views = 4
    memory_hint = ("set diffusion.gradient_checkpointing=true (the VAE encoder is recomputed in backward) and "
                   "keep diffusion.dtype=auto (fp16 on CUDA); MVDream always scores 4 views at 256 px")

    @dataclass
    class Config(DiffusersConfig):
        """The shared diffusers settings (:class:`~morph_diffusion.base.DiffusersConfig`) and MVDream's sources."""

        model: str = MVDREAM_REPO  # Hub repo, official .pt, folder holding it, or converted diffusers folder
        file: str = MVDREAM_FILE  # checkpoint file inside a Hub repo or folder
        text_encoder: str = ""  # "" = the checkpoint's own text tower + SD 2 tokenizer (docs/guides/weights.md); or a Hub id or folder with tokenizer/ and text_encoder/
        unet_config: str = ""  # diffusers UNet config.json for checkpoints of non-standard size

    def __init__(self, config: "MVDreamPrior.Config | None" = None) -> None:
        self.config = config or self.Config()
        device = resolve_device(self.config.device)
        dtype = resolve_dtype(self.config.dtype, device)
        unet, vae, tokenizer, text_encoder = self._load()
        self._init_modules(unet, vae, tokenizer, text_encoder, device, dtype)

    @classmethod
    def from_modules(cls, unet, vae, tokenizer, text_encoder, device: str = "", dtype: str = "auto",
                     gradient_checkpointing: bool = False, **settings) -> "MVDreamPrior":
        """A prior around already-built diffusers/transformers modules (random-init benchmarks).

        ``settings``: other Config fields (memory_format, compile, compile_mode, encoder_precision).
        """
        prior = cls.__new__(cls)
        prior.config = cls.Config(model="", device=device, dtype=dtype, gradient_checkpointing=gradient_checkpointing,
                                  **settings)
        resolved = resolve_device(device)
        prior._init_modules(unet, vae, tokenizer, text_encoder, resolved, resolve_dtype(dtype, resolved))
        return prior

    def _init_modules(self, unet, vae, tokenizer, text_encoder, device, dtype) -> None:
        attach_multiview_attention(unet, self.num_views)
        scheduler = mvdream_scheduler()
        self._setup(tokenizer=tokenizer, text_encoder=text_encoder, vae=vae, unet=unet,
                    alphas_cumprod=scheduler.alphas_cumprod, prediction_type=scheduler.config.prediction_type,
                    device=device, dtype=dtype, **self._settings(device))

    # -- loading ------------------------------------------------------------------------------

    @classmethod
    def locate_weights(cls, config: "MVDreamPrior.Config") -> None:
        """Raise ``WeightsNotFoundError`` now when a source is missing (cheap: nothing is read)."""
        prior = cls.__new__(cls)
        prior.config = config
        prior._locate()

    def _locate_model(self) -> Path | Missing:
        """The official checkpoint file, or a converted diffusers folder (``unet/``, ``vae/``)."""
        config = self.config
        path = Path(config.model).expanduser()
        if path.is_dir() and (path / config.file).is_file():
            return path / config.file
        if path.is_dir():
            if not (path / "unet" / "config.json").is_file():
                raise CheckpointError(f"{path} holds neither {config.file} nor a converted diffusers folder "
                                      f"(unet/, vae/); pass the .pt file, its folder or a converted folder")
            return path
        return locate(WeightSource("MVDream checkpoint", config.model, (config.file,), "diffusion.model",
                                   flag="--diffusion-path", filename=config.file, origin=MVDREAM_REPO))

    def _locate(self) -> tuple[Path, _TextParts]:
        """The checkpoint (or converted folder) and the folders of the text parts (mvdream_sources' order)."""
        config = self.config
        model = self._locate_model()
        # a damaged file the user named is the first thing to fix, not hidden behind a missing text encoder
        check_given_checkpoint(model, f"(the official {MVDREAM_FILE} is at https://huggingface.co/{MVDREAM_REPO})")
        if isinstance(model, Path) and model.is_dir() and (model / "text_encoder").is_dir():
            text = _TextParts((model, "converted MVDream folder"), (model, "converted MVDream folder"))
        elif config.text_encoder:
            found = _first([WeightSource("SD 2 text encoder and tokenizer", config.text_encoder,
                                         TOKENIZER_FILES + TEXT_ENCODER_FILES, "diffusion.text_encoder",
                                         origin=SD2_COMMUNITY_REPO)])
            text = _TextParts(found, found)
        else:
            encoder = _first(text_encoder_sources()) if isinstance(model, Path) and model.is_dir() else None
            text = _TextParts(_first(tokenizer_sources()), encoder)
        raise_missing("mvdream", [item for item in (model, *text.missing()) if isinstance(item, Missing)])
        if model.is_file():
            check_weight_file(model, f"(the official {MVDREAM_FILE} is at https://huggingface.co/{MVDREAM_REPO})")
        for folder, what in ((model, "the converted MVDream folder"), *text.folders()):
            if folder.is_dir():
                check_json_files(folder, what, f"restore it from the model's download (e.g. `morph weights fetch "
                                               f"mvdream`) or pass another folder")
        return model, text

    def _load(self):
        model, text = self._locate()
        records = {}
        with quiet_loading():
            if model.is_dir():
                unet, vae = self._load_converted(model)
                records["unet"] = weight_record("converted MVDream folder", model,
                                                ("unet/config.json", "unet/diffusion_pytorch_model.safetensors"))
                records["vae"] = weight_record("converted MVDream folder", model,
                                               ("vae/config.json", "vae/diffusion_pytorch_model.safetensors"))
                state_dict = None
            else:
                state_dict = read_checkpoint(model)
                unet, vae = self._convert(model, state_dict)
                records["unet"] = records["vae"] = weight_record(f"official checkpoint {model.name}", model)
            tokenizer = self._tokenizer(*text.tokenizer)
            records["tokenizer"] = weight_record(text.tokenizer[1], text.tokenizer[0], TOKENIZER_FILES)
            text_encoder, records["text_encoder"] = self._text_encoder(model, state_dict, text.text_encoder)
        if text_encoder.config.hidden_size != unet.config.cross_attention_dim:
            raise CheckpointError(f"the text encoder from {records['text_encoder']['path']} gives "
                                  f"{text_encoder.config.hidden_size}-wide embeddings but the UNet attends to "
                                  f"{unet.config.cross_attention_dim}; MVDream needs SD2.1-base's text encoder "
                                  f"(diffusion.text_encoder)")
        self.weight_sources = records
        return unet, vae, tokenizer, text_encoder

    def _load_converted(self, model: Path):
        from diffusers import AutoencoderKL, UNet2DConditionModel

        try:
            unet = UNet2DConditionModel.from_pretrained(model, subfolder="unet", local_files_only=True)
            vae = AutoencoderKL.from_pretrained(model, subfolder="vae", local_files_only=True)
        except _LOAD_ERRORS as exc:
            raise CheckpointError(f"cannot load the converted MVDream folder {model} ({type(exc).__name__}: "
                                  f"{str(exc).strip().splitlines()[0][:200]}); write it again with "
                                  f"save_pretrained or pass the official .pt") from exc
        if unet.config.class_embed_type != "projection":
            raise CheckpointError(f"{model}/unet has no camera embedding (class_embed_type="
                                  f"{unet.config.class_embed_type!r}, MVDream's is 'projection'): it is "
                                  f"not a converted MVDream folder")
        return unet, vae

    @staticmethod
    def _tokenizer(folder: Path, source: str):
        try:
            return sd2_tokenizer(folder)
        except _LOAD_ERRORS as exc:
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
            raise CheckpointError(f"{folder} ({source}) has no readable tokenizer/ ({first}); pass "
                                  f"diffusion.text_encoder=FOLDER of {SD2_COMMUNITY_REPO}") from exc

    def _text_encoder(self, model: Path, state_dict: dict | None, found: tuple[Path, str] | None):
        """(text encoder, its lock record): the checkpoint's own tower first, then mvdream_sources' order."""
        from transformers import CLIPTextModel

        if found is None and state_dict is not None and has_text_tower(state_dict):
            return text_encoder_from_checkpoint(state_dict, model), weight_record(CHECKPOINT_TOWER, model)
        if found is None:
            located = _first(text_encoder_sources())
            raise_missing("mvdream", [located] if isinstance(located, Missing) else [])
            found = located
        folder, source = found
        try:
            encoder = CLIPTextModel.from_pretrained(folder, subfolder="text_encoder", local_files_only=True)
        except _LOAD_ERRORS as exc:
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
            raise CheckpointError(f"{folder} is not a Stable Diffusion 2.1-base folder with tokenizer/ and "
                                  f"text_encoder/ ({first}); pass diffusion.text_encoder=FOLDER of "
                                  f"{SD2_COMMUNITY_REPO}") from exc
        return encoder, weight_record(source, folder, TEXT_ENCODER_FILES)

    def _convert(self, path: Path, state_dict: dict):
        check_mvdream_keys(path, list(state_dict))
        unet_config = load_unet_config(self.config.unet_config)
        return convert_unet(state_dict, unet_config, path), convert_vae(state_dict, unet_config["sample_size"], path)

    def save_pretrained(self, directory: str | Path, overwrite: bool = False) -> Path:
        """Write the converted model as a diffusers folder (unet/, vae/, text_encoder/, tokenizer/).

        ``overwrite`` replaces only a folder written here (``morph.owned_folder``).
        """
        from morph.owned_folder import FolderKind, replace_folder

        kind = FolderKind("mvdream-diffusers", ("unet/**", "vae/**", "text_encoder/**", "tokenizer/**", "scheduler/**"),
                          legacy_proof="unet/config.json", what="converted MVDream folder")
        size = sum(p.numel() * p.element_size() for module in (self.unet, self.vae, self.text_encoder)
                   for p in module.parameters())
        with replace_folder(directory, kind, overwrite=overwrite, expected_bytes=size) as tmp:
            self.unet.save_pretrained(tmp / "unet")
            self.vae.save_pretrained(tmp / "vae")
            self.text_encoder.save_pretrained(tmp / "text_encoder")
            self.tokenizer.save_pretrained(tmp / "tokenizer")
            mvdream_scheduler().save_pretrained(tmp / "scheduler")
        return Path(directory)

    # -- cameras ------------------------------------------------------------------------------

    def _unet_kwargs(self, cameras: Cameras | None, batch: int) -> dict:
        if cameras is None:
            raise RunError("MVDream needs the cameras of its views (predict_noise(..., cameras=...))")
        if cameras.num_views != batch:
            raise RunError(f"{cameras.num_views} cameras for {batch} views; give one camera per view")
        camera_input = mvdream_camera_input(cameras).to(device=self.device, dtype=self.dtype)
        return {"class_labels": camera_input}
