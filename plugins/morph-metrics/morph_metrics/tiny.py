"""A tiny random-weight CLIP, for trying ``morph score`` and for tests: never for real scores.

``write_random_clip(DIR)`` builds a small CLIP in Hugging Face's on-disk format (in a temporary
folder) and exports it with the real exporter (:func:`morph_metrics.export.export_clip`), so
``DIR`` is an ordinary mvclip folder; ``clip.json`` says ``"random_weights": true`` and a
``README.txt`` says what it is. ``morph dev tiny-models`` writes it as ``clip-random-weights/``
(hook ``morph_tiny_models``), and the mvclip metric names it as random when it scores with it.

Shapes: byte-level BPE vocabulary of the 256 byte symbols (plain and end-of-word), a few merges
and the two special tokens at the end (as in OpenAI's vocabulary); text width 32, 2 layers,
context 32; 64-px images in 16-px patches; embeddings of 16; non-default image statistics and
logit scale, so that tests see them read rather than assumed. The visual projection favours one
output component (``ANISOTROPY``), so that view-embedding norms differ strongly between images.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

__all__ = ["build_random_clip", "write_random_clip", "FOLDER_NAME", "LOGIT_SCALE", "IMAGE_SIZE", "CONTEXT_LENGTH",
           "IMAGE_MEAN", "IMAGE_STD", "ANISOTROPY"]

FOLDER_NAME = "clip-random-weights"
LOGIT_SCALE = 42.0
IMAGE_SIZE = 64
CONTEXT_LENGTH = 32
IMAGE_MEAN = [0.5, 0.4, 0.3]
IMAGE_STD = [0.2, 0.25, 0.3]
ANISOTROPY = 80.0
_README = """RANDOM WEIGHTS: this CLIP was initialised at random (seed {seed}) by `morph dev tiny-models`.
Its scores mean nothing. It is here to try `morph score` and its options without the Hub:

    morph score RUN_FOLDER_OR_MESH --prompt "an old sea captain" --model path/to/{name}

For real scores export a real CLIP: `morph metric export-clip openai/clip-vit-base-patch32`
(network once), or `morph metric export-clip /path/to/local/clip-folder` (a save_pretrained folder).
"""


def _byte_symbols() -> list[str]:
    from tokenizers.pre_tokenizers import ByteLevel

    return sorted(ByteLevel.alphabet())


def build_random_clip(folder: Path, seed: int = 0) -> Path:
    """A random-weight ``CLIPModel`` + tokenizer + image processor saved in Hugging Face format at ``folder``."""
    import torch
    from transformers import CLIPConfig, CLIPImageProcessorPil, CLIPModel, CLIPTokenizer

    symbols = _byte_symbols()
    merges = [("c", "a"), ("ca", "t</w>"), ("o", "l"), ("ol", "d</w>")]
    words = ["ca", "cat</w>", "ol", "old</w>"]
    tokens = symbols + [s + "</w>" for s in symbols] + words + ["<|startoftext|>", "<|endoftext|>"]
    vocab = {token: i for i, token in enumerate(tokens)}
    tokenizer = CLIPTokenizer(vocab=vocab, merges=merges, model_max_length=CONTEXT_LENGTH)
    bos, eos = vocab["<|startoftext|>"], vocab["<|endoftext|>"]
    config = CLIPConfig(
        text_config=dict(vocab_size=len(vocab), hidden_size=32, intermediate_size=64, num_hidden_layers=2,
                         num_attention_heads=2, max_position_embeddings=CONTEXT_LENGTH, bos_token_id=bos,
                         eos_token_id=eos, pad_token_id=eos),
        vision_config=dict(hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=2,
                           image_size=IMAGE_SIZE, patch_size=16),
        projection_dim=16, logit_scale_init_value=math.log(LOGIT_SCALE))
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        model = CLIPModel(config).eval()
    with torch.no_grad():
        model.visual_projection.weight[1:] /= ANISOTROPY
    processor = CLIPImageProcessorPil(size={"shortest_edge": IMAGE_SIZE},
                                      crop_size={"height": IMAGE_SIZE, "width": IMAGE_SIZE},
                                      image_mean=IMAGE_MEAN, image_std=IMAGE_STD)
    folder.mkdir(parents=True, exist_ok=True)
    model.save_pretrained(folder)
    tokenizer.save_pretrained(folder)
    processor.save_pretrained(folder)
    return folder


def write_random_clip(folder: str | Path, seed: int = 0) -> dict:
    """Export a random-weight CLIP to the mvclip folder ``folder`` (which must not exist); returns its clip.json."""
    from morph.atomic import write_json, write_text
    from morph.owned_folder import record_owned_file

    from .export import export_clip
    from .folder import MANIFEST

    folder = Path(folder)
    with tempfile.TemporaryDirectory(prefix="morph-random-clip-") as scratch:
        source = build_random_clip(Path(scratch) / "hf", seed)
        manifest = export_clip(str(source), folder)
    manifest.update(source=f"random weights, seed {seed} (morph dev tiny-models)", random_weights=True)
    write_json(folder / MANIFEST, manifest)
    write_text(folder / "README.txt", _README.format(seed=seed, name=folder.name))
    record_owned_file(folder, "README.txt")
    return manifest
