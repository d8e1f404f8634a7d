"""onnxruntime sessions for the two CLIP towers and the ``tokenizers`` tokenizer; no torch.

Each tower is checked on load by its tensor names and embedding width, so a swapped or foreign
ONNX file fails with the folder and the fix rather than with an onnxruntime shape error later.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from morph.errors import CheckpointError, ConfigError, UsageError

from .folder import IMAGE_INPUTS, IMAGE_OUTPUT, TEXT_INPUTS, TEXT_OUTPUT, ClipFolder

__all__ = ["onnx_providers", "ClipTowers"]


def onnx_providers(device: str, providers: list[str] | None = None) -> list:
    """onnxruntime execution providers for a morph device string (``cpu``, ``cuda``, ``cuda:N``, ``auto``).

    An explicit ``providers`` list is used as given (after checking each is available).
    """
    import onnxruntime as ort

    available = ort.get_available_providers()
    if providers:
        missing = [p for p in providers if p not in available]
        if missing:
            raise ConfigError(f"onnxruntime providers {missing} are not available here; available: {available}")
        return list(providers)
    if device == "auto":
        device = "cuda" if "CUDAExecutionProvider" in available else "cpu"
    if device == "cpu":
        return ["CPUExecutionProvider"]
    if device == "cuda" or device.startswith("cuda:"):
        if "CUDAExecutionProvider" not in available:
            raise ConfigError(f"metric.device={device!r} but this onnxruntime has no CUDA provider "
                              f"(available: {available}); install onnxruntime-gpu or use metric.device=cpu")
        index = int(device.partition(":")[2] or 0)
        return [("CUDAExecutionProvider", {"device_id": index}), "CPUExecutionProvider"]
    raise ConfigError(f"metric.device={device!r} is not one of cpu, cuda, cuda:N, auto")


def _session(path: Path, providers: list, num_threads: int):
    import onnxruntime as ort

    options = ort.SessionOptions()
    if num_threads > 0:
        options.intra_op_num_threads = num_threads
    try:
        return ort.InferenceSession(str(path), sess_options=options, providers=providers)
    except Exception as exc:  # onnxruntime raises its own untyped errors for unreadable models
        raise CheckpointError(f"onnxruntime cannot load {path}: {exc}; re-export with "
                              f"`morph metric export-clip SRC {path.parent} --overwrite`") from exc


def _check_tower(session, path: Path, what: str, inputs: tuple[str, ...], output: str, embed_dim: int) -> None:
    names = tuple(i.name for i in session.get_inputs())
    outputs = [o for o in session.get_outputs() if o.name == output]
    if names != inputs or not outputs:
        raise CheckpointError(
            f"{path} is not a CLIP {what} tower: it takes {list(names)} and returns "
            f"{[o.name for o in session.get_outputs()]}, expected {list(inputs)} -> {output!r} "
            f"(are the tower files swapped or from another export?); re-export with "
            f"`morph metric export-clip SRC {path.parent} --overwrite`")
    width = outputs[0].shape[-1]
    if isinstance(width, int) and width != embed_dim:
        raise CheckpointError(f"{path} returns {width}-d embeddings but clip.json says embed_dim={embed_dim}; "
                              f"the files come from different exports — re-export the folder")


class ClipTowers:
    """Both towers of one exported folder, with tokenisation.

    ``image_embeds(pixel_values [B, 3, S, S] float32) -> [B, D] float32`` and
    ``text_embeds(prompts) -> [P, D] float32``: projected, *unnormalised* embeddings.
    """

    def __init__(self, clip: ClipFolder, providers: list, num_threads: int = 0) -> None:
        from tokenizers import Tokenizer

        self.clip = clip
        self.image_session = _session(clip.image_tower, providers, num_threads)
        self.text_session = _session(clip.text_tower, providers, num_threads)
        _check_tower(self.image_session, clip.image_tower, "image", IMAGE_INPUTS, IMAGE_OUTPUT, clip.embed_dim)
        _check_tower(self.text_session, clip.text_tower, "text", TEXT_INPUTS, TEXT_OUTPUT, clip.embed_dim)
        try:
            self.tokenizer = Tokenizer.from_file(str(clip.tokenizer))
        except Exception as exc:  # tokenizers raises a bare Exception for malformed files
            raise CheckpointError(f"cannot read the tokenizer {clip.tokenizer}: {exc}; re-export the folder") from exc
        self.tokenizer.no_padding()
        self.tokenizer.no_truncation()

    def image_embeds(self, pixel_values: np.ndarray, batch_size: int = 32) -> np.ndarray:
        chunks = [self.image_session.run([IMAGE_OUTPUT], {"pixel_values": pixel_values[i:i + batch_size]})[0]
                  for i in range(0, len(pixel_values), max(1, batch_size))]
        return np.concatenate(chunks).astype(np.float32, copy=False)

    def tokenize(self, prompts: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """prompts -> (input_ids, attention_mask), each [P, L] int64, padded with the pad id.

        Prompts longer than the context (77 tokens for OpenAI CLIP) are cut, keeping the final
        end-of-text token, as CLIP's tokenizer does with truncation; a warning names them.
        """
        if not prompts or not all(isinstance(p, str) for p in prompts):
            raise UsageError(f"prompts must be a non-empty list of strings; got {prompts!r}")
        limit = self.clip.context_length
        rows = []
        for prompt, encoding in zip(prompts, self.tokenizer.encode_batch(prompts)):
            ids = list(encoding.ids)
            if len(ids) > limit:
                warnings.warn(f"prompt {prompt[:40]!r}… has {len(ids)} tokens; CLIP reads {limit}, the rest is cut",
                              stacklevel=3)
                ids = ids[:limit - 1] + ids[-1:]
            rows.append(ids)
        length = max(len(r) for r in rows)
        input_ids = np.full((len(rows), length), self.clip.pad_token_id, dtype=np.int64)
        attention_mask = np.zeros((len(rows), length), dtype=np.int64)
        for i, ids in enumerate(rows):
            input_ids[i, :len(ids)] = ids
            attention_mask[i, :len(ids)] = 1
        return input_ids, attention_mask

    def text_embeds(self, prompts: list[str]) -> np.ndarray:
        input_ids, attention_mask = self.tokenize(prompts)
        (embeds,) = self.text_session.run([TEXT_OUTPUT], {"input_ids": input_ids, "attention_mask": attention_mask})
        return embeds.astype(np.float32, copy=False)
