"""Tiny random-weight models in the real on-disk formats, so every loader runs offline.

``write_tiny_models(DIR)`` (``morph dev tiny-models DIR``) writes::

    sd15/                          SD1.5 diffusers folder (byte-level CLIP tokenizer built locally)
    sd15-single.safetensors        the same weights as one LDM checkpoint (civitai layout)
    lora-kohya.safetensors         a LoRA (UNet + text encoder, rank 4, alpha 8) in kohya layout
    lora-peft/pytorch_lora_weights.safetensors   the same LoRA in diffusers/peft layout
    mvdream/sd-v2.1-base-4view.pt  official-layout MVDream checkpoint (plain LDM state dict)
    mvdream/unet_config.json       its diffusers UNet config (the checkpoint is not full size)
    sd21-text/                     SD2.1-style tokenizer/ and text_encoder/ for MVDream
    manifest.json                  config overrides that select each model

and, with ``extras=True`` (the command's default), what other installed plugins add through the
``morph_tiny_models`` hook, listed in ``extras.json`` (morph-metrics: ``clip-random-weights/``,
a random-weight CLIP export for trying ``morph score``).

Shapes (≈1 M UNet parameters): UNet sample 8, channels (32, 64), one layer per block,
attention in the second level, head dim 8; VAE four 32-channel levels (factor 8: 64 px ->
8×8 latents); CLIP text encoder hidden 32 (SD1.5) or 48 (SD2.1-style, gelu), 2 layers,
vocab 514 (256 bytes, 256 bytes + ``</w>``, start, end; no merges). LoRA ``lora_B`` matrices
are zero-initialised by peft and would make a LoRA a no-op, so they are randomised.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import torch

from .ldm_layout import UNET_PREFIX, VAE_PREFIX, clip_text_to_ldm, unet_to_ldm, vae_to_ldm

__all__ = ["TinyModels", "write_tiny_models", "tiny_tokenizer", "tiny_unet_config", "random_mvdream_modules"]

SD15_TEXT_WIDTH = 32
SD21_TEXT_WIDTH = 48
LORA_RANK, LORA_ALPHA = 4, 8
#: bytes the folder takes (17.3 MB measured, seed 0), for the message of a full disk
TINY_MODELS_BYTES = 17_400_000
_UNET_LORA_TARGETS = ["to_q", "to_k", "to_v", "to_out.0"]
_TEXT_LORA_TARGETS = ["q_proj", "k_proj", "v_proj", "out_proj"]


@dataclass(frozen=True)
class TinyModels:
    """Paths written by :func:`write_tiny_models`."""

    root: Path
    #: what other plugins added (hook ``morph_tiny_models``): {"path", "what", "use"} or {"skipped"}
    extras: tuple = ()

    @property
    def sd15(self) -> Path:
        return self.root / "sd15"

    @property
    def sd15_single(self) -> Path:
        return self.root / "sd15-single.safetensors"

    @property
    def lora_kohya(self) -> Path:
        return self.root / "lora-kohya.safetensors"

    @property
    def lora_peft(self) -> Path:
        return self.root / "lora-peft" / "pytorch_lora_weights.safetensors"

    @property
    def mvdream_checkpoint(self) -> Path:
        return self.root / "mvdream" / "sd-v2.1-base-4view.pt"

    @property
    def mvdream_unet_config(self) -> Path:
        return self.root / "mvdream" / "unet_config.json"

    @property
    def sd21_text(self) -> Path:
        return self.root / "sd21-text"

    def overrides(self) -> dict[str, dict]:
        """Diffusion-section config overrides per plugin name (also written to manifest.json)."""
        return {
            "sd15": {"model": str(self.sd15)},
            "lora": {"model": str(self.sd15), "loras": [str(self.lora_kohya)], "lora_weights": [1.0]},
            "mvdream": {"model": str(self.mvdream_checkpoint), "text_encoder": str(self.sd21_text),
                        "unet_config": str(self.mvdream_unet_config)},
        }


# -- components -----------------------------------------------------------------------------------

def tiny_tokenizer(pad_token: str = "<|endoftext|>", max_length: int = 77):
    """A byte-level CLIP tokenizer without merges: every byte is a token (ids 0–511), start 512, end 513."""
    from tokenizers import pre_tokenizers
    from transformers import CLIPTokenizer

    symbols = sorted(pre_tokenizers.ByteLevel.alphabet())
    vocab = {symbol: i for i, symbol in enumerate(symbols)}
    vocab.update({symbol + "</w>": i + len(symbols) for i, symbol in enumerate(symbols)})
    vocab["<|startoftext|>"], vocab["<|endoftext|>"] = 2 * len(symbols), 2 * len(symbols) + 1
    return CLIPTokenizer(vocab=vocab, merges=[], pad_token=pad_token, model_max_length=max_length)


def _text_encoder(hidden: int, act: str, tokenizer):
    from transformers import CLIPTextConfig, CLIPTextModel

    return CLIPTextModel(CLIPTextConfig(
        hidden_size=hidden, intermediate_size=37, num_hidden_layers=2, num_attention_heads=4,
        vocab_size=len(tokenizer), max_position_embeddings=tokenizer.model_max_length, hidden_act=act,
        projection_dim=hidden, bos_token_id=tokenizer.bos_token_id, eos_token_id=tokenizer.eos_token_id,
        pad_token_id=tokenizer.pad_token_id))


def tiny_unet_config(cross_attention_dim: int, camera: bool = False) -> dict:
    """UNet2DConditionModel config of the tiny models; ``camera`` adds MVDream's 16-value embedding."""
    config = {
        "sample_size": 8, "block_out_channels": [32, 64], "layers_per_block": 1,
        "down_block_types": ["DownBlock2D", "CrossAttnDownBlock2D"],
        "up_block_types": ["CrossAttnUpBlock2D", "UpBlock2D"],
        "cross_attention_dim": cross_attention_dim, "attention_head_dim": 8, "norm_num_groups": 32,
    }
    if camera:
        config.update(class_embed_type="projection", projection_class_embeddings_input_dim=16,
                      use_linear_projection=True, flip_sin_to_cos=True, freq_shift=0)
    return config


def _vae():
    from diffusers import AutoencoderKL

    return AutoencoderKL(block_out_channels=(32, 32, 32, 32), down_block_types=("DownEncoderBlock2D",) * 4,
                         up_block_types=("UpDecoderBlock2D",) * 4, latent_channels=4, sample_size=64,
                         layers_per_block=1, norm_num_groups=32)


def _sd15_pipeline():
    from diffusers import PNDMScheduler, StableDiffusionPipeline, UNet2DConditionModel

    tokenizer = tiny_tokenizer()
    scheduler = PNDMScheduler(beta_start=0.00085, beta_end=0.012, beta_schedule="scaled_linear",
                              num_train_timesteps=1000, skip_prk_steps=True, steps_offset=1, set_alpha_to_one=False)
    return StableDiffusionPipeline(
        vae=_vae(), text_encoder=_text_encoder(SD15_TEXT_WIDTH, "quick_gelu", tokenizer), tokenizer=tokenizer,
        unet=UNet2DConditionModel(**tiny_unet_config(SD15_TEXT_WIDTH)), scheduler=scheduler,
        safety_checker=None, feature_extractor=None, requires_safety_checker=False)


# -- writers --------------------------------------------------------------------------------------

def _write_single_file(path: Path, pipeline) -> None:
    from safetensors.torch import save_file

    state = {UNET_PREFIX + k: v for k, v in unet_to_ldm(pipeline.unet.state_dict(), pipeline.unet.config).items()}
    state.update({VAE_PREFIX + k: v for k, v in vae_to_ldm(pipeline.vae.state_dict(), pipeline.vae.config).items()})
    state.update(clip_text_to_ldm(pipeline.text_encoder.state_dict()))
    save_file({k: v.contiguous() for k, v in state.items()}, str(path))


def _kohya_layout(prefix: str, peft_state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """peft LoRA keys (``…to_q.lora_A.weight``) -> kohya (``lora_unet_…_to_q.lora_down.weight`` + ``.alpha``)."""
    converted = {}
    for key, value in peft_state.items():
        module, kind = key.rsplit(".lora_", 1)
        name = prefix + module.replace(".", "_")
        converted[f"{name}.{'lora_down' if kind.startswith('A') else 'lora_up'}.weight"] = value.contiguous()
        converted[f"{name}.alpha"] = torch.tensor(float(LORA_ALPHA))
    return converted


def _write_loras(root: Path, pipeline) -> None:
    """One random LoRA, written twice: kohya layout and diffusers/peft layout (with its alpha metadata)."""
    from peft import LoraConfig
    from peft.utils import get_peft_model_state_dict
    from safetensors.torch import save_file

    unet, text_encoder = pipeline.unet, pipeline.text_encoder
    unet.add_adapter(LoraConfig(r=LORA_RANK, lora_alpha=LORA_ALPHA, target_modules=_UNET_LORA_TARGETS))
    text_encoder.add_adapter(LoraConfig(r=LORA_RANK, lora_alpha=LORA_ALPHA, target_modules=_TEXT_LORA_TARGETS))
    with torch.no_grad():
        for module in (unet, text_encoder):
            for name, param in module.named_parameters():
                if "lora_B" in name:
                    param.normal_(0.0, 0.1)
    unet_state = get_peft_model_state_dict(unet)
    # Published SD1.5 LoRAs name text-encoder layers as transformers 4 did (text_model.encoder…).
    text_state = {"text_model." + k: v for k, v in get_peft_model_state_dict(text_encoder).items()}
    save_file({**_kohya_layout("lora_unet_", unet_state), **_kohya_layout("lora_te_", text_state)},
              str(root / "lora-kohya.safetensors"))
    metadata = {"r": LORA_RANK, "lora_alpha": LORA_ALPHA}
    pipeline.save_lora_weights(root / "lora-peft", unet_lora_layers=unet_state, text_encoder_lora_layers=text_state,
                               unet_lora_adapter_metadata={**metadata, "target_modules": _UNET_LORA_TARGETS},
                               text_encoder_lora_adapter_metadata={**metadata, "target_modules": _TEXT_LORA_TARGETS})


def _write_mvdream(root: Path) -> None:
    """An official-layout MVDream checkpoint (UNet with ``camera_embed``, VAE) and its UNet config."""
    from diffusers import UNet2DConditionModel

    config = tiny_unet_config(SD21_TEXT_WIDTH, camera=True)
    unet, vae = UNet2DConditionModel(**config), _vae()
    state = {UNET_PREFIX + k: v for k, v in
             unet_to_ldm(unet.state_dict(), unet.config, class_embedding_name="camera_embed").items()}
    state.update({VAE_PREFIX + k: v for k, v in vae_to_ldm(vae.state_dict(), vae.config).items()})
    (root / "mvdream").mkdir()
    torch.save({k: v.contiguous() for k, v in state.items()}, root / "mvdream" / "sd-v2.1-base-4view.pt")
    (root / "mvdream" / "unet_config.json").write_text(json.dumps(dict(unet.config), indent=2) + "\n")


def _write_sd21_text(root: Path) -> None:
    tokenizer = tiny_tokenizer(pad_token="!")  # SD2.1's tokenizer pads with "!"
    _text_encoder(SD21_TEXT_WIDTH, "gelu", tokenizer).save_pretrained(root / "sd21-text" / "text_encoder")
    tokenizer.save_pretrained(root / "sd21-text" / "tokenizer")


def _folder_kind():
    from morph.owned_folder import FolderKind

    return FolderKind("tiny-models", ("sd15/**", "sd15-single.safetensors", "lora-kohya.safetensors",
                                      "lora-peft/pytorch_lora_weights.safetensors", "mvdream/sd-v2.1-base-4view.pt",
                                      "mvdream/unet_config.json", "sd21-text/**", "manifest.json", "extras.json"),
                      legacy_proof="manifest.json", what="tiny-models folder")


def write_tiny_models(directory: str | Path, seed: int = 0, overwrite: bool = False,
                      extras: bool = False) -> TinyModels:
    """Write every tiny model under ``directory`` (atomically, as one folder); same seed, same bytes.

    ``overwrite`` replaces only a folder this function wrote (``morph.owned_folder``): a folder
    holding anything else is an ``OutputExistsError`` naming those files. ``extras``: also the
    tiny models other installed plugins add (hook ``morph_tiny_models``; listed in ``extras.json``).
    """
    from morph.errors import OutputExistsError
    from morph.owned_folder import replace_folder

    from .runtime import quiet_loading

    directory = Path(directory)
    if directory.exists() and not overwrite:
        raise OutputExistsError(f"{directory} exists; choose a new folder or overwrite it "
                                f"(morph dev tiny-models --overwrite)")
    with replace_folder(directory, _folder_kind(), overwrite=overwrite, command="morph dev tiny-models",
                        expected_bytes=TINY_MODELS_BYTES) as tmp, quiet_loading(), torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        pipeline = _sd15_pipeline()
        pipeline.save_pretrained(tmp / "sd15")
        _write_single_file(tmp / "sd15-single.safetensors", pipeline)
        _write_loras(tmp, pipeline)
        _write_mvdream(tmp)
        _write_sd21_text(tmp)
        models = TinyModels(directory)
        (tmp / "manifest.json").write_text(json.dumps(models.overrides(), indent=2) + "\n")
        added = _write_extras(tmp, seed) if extras else ()
    return TinyModels(directory, added)


def _write_extras(folder: Path, seed: int) -> tuple:
    """Every ``morph_tiny_models`` hook's models in ``folder``; their descriptions go to ``extras.json``."""
    from morph.hooks import get_plugin_manager

    added = tuple(result for result in get_plugin_manager().hook.morph_tiny_models(folder=folder, seed=seed)
                  if result)
    (folder / "extras.json").write_text(json.dumps(list(added), indent=2) + "\n")
    return added


def random_mvdream_modules(full_size: bool = True, device: str | torch.device = "cpu", seed: int = 0):
    """(unet, vae, tokenizer, text_encoder) with random weights; full size = MVDream's real shapes.

    For benchmarks: the full-size UNet (867.57 M parameters) and SD VAE are built directly on
    ``device``; the text encoder is a one-layer stand-in of the right width (1024), since text
    is encoded once per run and does not affect a step's cost.
    """
    from diffusers import AutoencoderKL, UNet2DConditionModel
    from transformers import CLIPTextConfig, CLIPTextModel

    from .mvdream_checkpoint import MVDREAM_UNET_CONFIG

    with torch.random.fork_rng(devices=[]), torch.device(device):
        torch.manual_seed(seed)
        if not full_size:
            return (UNet2DConditionModel(**tiny_unet_config(SD21_TEXT_WIDTH, camera=True)), _vae(),
                    tiny_tokenizer(pad_token="!"), _text_encoder(SD21_TEXT_WIDTH, "gelu", tiny_tokenizer()))
        tokenizer = tiny_tokenizer(pad_token="!")
        unet = UNet2DConditionModel.from_config(MVDREAM_UNET_CONFIG)
        vae = AutoencoderKL(block_out_channels=(128, 256, 512, 512), down_block_types=("DownEncoderBlock2D",) * 4,
                            up_block_types=("UpDecoderBlock2D",) * 4, latent_channels=4, sample_size=256,
                            layers_per_block=2)
        text_encoder = CLIPTextModel(CLIPTextConfig(
            hidden_size=1024, intermediate_size=1024, num_hidden_layers=1, num_attention_heads=16,
            vocab_size=len(tokenizer), max_position_embeddings=77, hidden_act="gelu",
            bos_token_id=tokenizer.bos_token_id, eos_token_id=tokenizer.eos_token_id,
            pad_token_id=tokenizer.pad_token_id))
    return unet, vae, tokenizer, text_encoder
