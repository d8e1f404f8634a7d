"""Helpers of the metric tests: a tiny random-weight CLIP in the real Hugging Face on-disk format
(no Hub access), and an in-process runner of the morph CLI.

Byte-level BPE vocabulary of the 256 byte symbols (plain and end-of-word) plus a few merges and
the two special tokens at the end (as in OpenAI's vocabulary); 64-px images in 16-px patches;
non-default image statistics and logit scale, so a test sees them read rather than assumed.
"""

from __future__ import annotations

import math
from pathlib import Path

LOGIT_SCALE = 42.0
IMAGE_SIZE = 64
CONTEXT_LENGTH = 32
IMAGE_MEAN = [0.5, 0.4, 0.3]
IMAGE_STD = [0.2, 0.25, 0.3]
#: the visual projection favours one output component by this factor, so that the norms of view
#: embeddings differ strongly between images (black vs cyan: about 9x)
ANISOTROPY = 80.0


def _byte_symbols() -> list[str]:
    from tokenizers.pre_tokenizers import ByteLevel

    return sorted(ByteLevel.alphabet())


def build_tiny_clip(folder: Path) -> Path:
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
    torch.manual_seed(0)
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


def run_cli(*args: str):
    """Invoke the morph Typer app in-process; returns typer's Result (exceptions captured, not printed)."""
    from typer.testing import CliRunner

    from morph_cli.app import app

    return CliRunner().invoke(app, [str(a) for a in args])
