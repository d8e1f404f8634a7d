"""``mvdream``: MVDream (SD2.1-base fine-tuned on 4 views of one object) on stock diffusers.

``model`` is the Hub repository ``MVDream/MVDream`` (file ``file``), a local official ``.pt``,
a folder holding it, or a converted diffusers folder (``unet/``, ``vae/``; written by
:meth:`MVDreamPrior.save_pretrained`). The official checkpoint is converted in memory
(``mvdream_checkpoint``); its OpenCLIP text tower is not used: the text encoder is
SD2.1-base's HF ``text_encoder`` (OpenCLIP ViT-H/14 penultimate layer + final layer norm,
[1, 77, 1024]) from ``text_encoder`` (Hub id or folder with ``tokenizer/`` and
``text_encoder/``). ``unet_config`` (a diffusers UNet config.json) loads checkpoints of other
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

from .base import DiffusersPrior
from .cameras import mvdream_camera_input
from .file_checks import check_given_checkpoint, check_json_files, check_weight_file
from .multiview import attach_multiview_attention
from .mvdream_checkpoint import check_mvdream_keys, convert_unet, convert_vae, load_unet_config
from .precision import EncoderPrecision
from .runtime import MemoryFormat, quiet_loading, resolve_device, resolve_dtype, resolve_memory_format
from .sd_loading import read_checkpoint
from .weights import Missing, WeightSource, locate, raise_missing

__all__ = ["MVDreamPrior", "MVDREAM_REPO", "MVDREAM_FILE", "SD21_BASE_REPO", "mvdream_scheduler"]

MVDREAM_REPO = "MVDream/MVDream"
MVDREAM_FILE = "sd-v2.1-base-4view.pt"
SD21_BASE_REPO = "stabilityai/stable-diffusion-2-1-base"
_TEXT_FILES = ("tokenizer/*", "text_encoder/config.json", "text_encoder/model.safetensors")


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
    class Config:
        """``dtype`` and ``compile_mode`` are text, not Enums: ``model``, ``device`` and ``dtype`` are ``str`` in
        every diffusion plugin's contract (``morph.testing.DiffusionPriorTests``), and torch's compile modes
        have hyphens (``reduce-overhead``). ``resolve_dtype`` checks the dtype when the prior is built."""

        model: str = MVDREAM_REPO  # Hub repo, official .pt, folder holding it, or converted diffusers folder
        file: str = MVDREAM_FILE  # checkpoint file inside a Hub repo or folder
        text_encoder: str = SD21_BASE_REPO  # Hub id or folder with tokenizer/ and text_encoder/
        unet_config: str = ""  # diffusers UNet config.json for checkpoints of non-standard size
        device: str = ""  # "" = cuda if available, else cpu
        dtype: str = "auto"  # auto = fp16 on CUDA, fp32 on CPU; or fp16, bf16 (Ampere and later), fp32
        gradient_checkpointing: bool = False  # recompute the VAE encoder in backward: less memory
        encoder_precision: EncoderPrecision = EncoderPrecision.fp32  # VAE encoder: fp32, autocast (fp32 weights, half compute, scaled gradient), model
        memory_format: MemoryFormat = MemoryFormat.auto  # auto = channels_last UNet and VAE on CUDA; channels_last, contiguous
        compile: bool = False  # torch.compile the UNet (first step compiles: tens of seconds)
        compile_mode: str = "default"  # torch.compile mode: default, reduce-overhead, max-autotune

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
        config = self.config
        self._setup(tokenizer=tokenizer, text_encoder=text_encoder, vae=vae, unet=unet,
                    alphas_cumprod=scheduler.alphas_cumprod, prediction_type=scheduler.config.prediction_type,
                    device=device, dtype=dtype, gradient_checkpointing=config.gradient_checkpointing,
                    memory_format=resolve_memory_format(config.memory_format, device),
                    compile_unet=config.compile, compile_mode=config.compile_mode,
                    encoder_precision=config.encoder_precision)

    # -- loading ------------------------------------------------------------------------------

    @classmethod
    def locate_weights(cls, config: "MVDreamPrior.Config") -> None:
        """Raise ``WeightsNotFoundError`` now when a source is missing (cheap: nothing is read)."""
        prior = cls.__new__(cls)
        prior.config = config
        prior._locate()

    def _locate(self) -> tuple[Path, Path | None]:
        """(official checkpoint file or converted diffusers folder, text-encoder folder or None)."""
        config = self.config
        path = Path(config.model).expanduser()
        if path.is_dir() and (path / config.file).is_file():
            model: Path | Missing = path / config.file
        elif path.is_dir():
            if not (path / "unet" / "config.json").is_file():
                raise CheckpointError(f"{path} holds neither {config.file} nor a converted diffusers folder "
                                      f"(unet/, vae/); pass the .pt file, its folder or a converted folder")
            if (path / "text_encoder").is_dir():
                return path, None  # a complete converted folder brings its own text encoder
            model = path
        else:
            model = locate(WeightSource("MVDream checkpoint", config.model, (config.file,), "diffusion.model",
                                        flag="--diffusion-path", filename=config.file, origin=MVDREAM_REPO))
        check_given_checkpoint(model, f"(the official {MVDREAM_FILE} is at https://huggingface.co/{MVDREAM_REPO})")
        text = locate(WeightSource("SD2.1-base text encoder and tokenizer", config.text_encoder, _TEXT_FILES,
                                   "diffusion.text_encoder", origin=SD21_BASE_REPO))
        raise_missing("mvdream", [item for item in (model, text) if isinstance(item, Missing)])
        if model.is_file():
            check_weight_file(model, f"(the official {MVDREAM_FILE} is at https://huggingface.co/{MVDREAM_REPO})")
        for folder, what in ((model, "the converted MVDream folder"), (text, "the text-encoder folder")):
            if folder is not None and folder.is_dir():
                check_json_files(folder, what, f"restore it from the model's download (e.g. `hf download "
                                               f"{MVDREAM_REPO if folder == model else SD21_BASE_REPO}`) or pass "
                                               f"another folder")
        return model, text

    def _load(self):
        from diffusers import AutoencoderKL, UNet2DConditionModel
        from transformers import CLIPTextModel, CLIPTokenizer

        model, text = self._locate()
        text = text or model
        with quiet_loading():
            if model.is_dir():
                try:
                    unet = UNet2DConditionModel.from_pretrained(model, subfolder="unet", local_files_only=True)
                    vae = AutoencoderKL.from_pretrained(model, subfolder="vae", local_files_only=True)
                except (OSError, ValueError, RuntimeError, EOFError, pickle.UnpicklingError, TypeError,
                        KeyError) as exc:
                    raise CheckpointError(f"cannot load the converted MVDream folder {model} ({type(exc).__name__}: "
                                          f"{str(exc).strip().splitlines()[0][:200]}); write it again with "
                                          f"save_pretrained or pass the official .pt") from exc
                if unet.config.class_embed_type != "projection":
                    raise CheckpointError(f"{model}/unet has no camera embedding (class_embed_type="
                                          f"{unet.config.class_embed_type!r}, MVDream's is 'projection'): it is "
                                          f"not a converted MVDream folder")
            else:
                unet, vae = self._convert(model)
            try:
                tokenizer = CLIPTokenizer.from_pretrained(text, subfolder="tokenizer", local_files_only=True)
                text_encoder = CLIPTextModel.from_pretrained(text, subfolder="text_encoder", local_files_only=True)
            except (OSError, ValueError, RuntimeError, EOFError, pickle.UnpicklingError, TypeError,
                    KeyError) as exc:
                first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
                raise CheckpointError(f"{text} is not a Stable Diffusion 2.1-base folder with tokenizer/ and "
                                      f"text_encoder/ ({first}); pass diffusion.text_encoder=FOLDER of "
                                      f"{SD21_BASE_REPO}") from exc
        if text_encoder.config.hidden_size != unet.config.cross_attention_dim:
            raise CheckpointError(f"the text encoder in {text} gives {text_encoder.config.hidden_size}-wide "
                                  f"embeddings but the UNet attends to {unet.config.cross_attention_dim}; MVDream "
                                  f"needs SD2.1-base's text encoder (diffusion.text_encoder)")
        return unet, vae, tokenizer, text_encoder

    def _convert(self, path: Path):
        state_dict = read_checkpoint(path)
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
