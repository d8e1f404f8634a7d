"""The mvclip metric: the thesis formula against torch, preprocessing, inputs, and its errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from morph.errors import CheckpointError, ConfigError, MorphError, WeightsNotFoundError
from morph_metrics.tiny import CONTEXT_LENGTH, IMAGE_SIZE, LOGIT_SCALE

pytestmark = pytest.mark.slow  # the session fixture exports a tiny CLIP (~10 s on 2 cores)

PROMPT = "an old cat"


@pytest.fixture(scope="module")
def metric(exported_clip):
    from morph_metrics.mvclip import MVCLIPMetric

    return MVCLIPMetric(MVCLIPMetric.Config(model=str(exported_clip)))


@pytest.fixture(scope="module")
def reference(tiny_clip_source):
    """transformers' own model, tokenizer and PIL image processor for the tiny CLIP."""
    from transformers import CLIPImageProcessorPil, CLIPModel, CLIPTokenizer

    return (CLIPModel.from_pretrained(tiny_clip_source).eval(), CLIPTokenizer.from_pretrained(tiny_clip_source),
            CLIPImageProcessorPil.from_pretrained(tiny_clip_source))


def torch_embeddings(reference, views_uint8_hwc: np.ndarray, prompt: str):
    import torch

    model, tokenizer, processor = reference
    pixels = processor(images=list(views_uint8_hwc), return_tensors="pt")["pixel_values"]
    with torch.no_grad():
        image = model.get_image_features(pixel_values=pixels).pooler_output.double()
        text = model.get_text_features(**tokenizer([prompt], return_tensors="pt")).pooler_output[0].double()
    return image, text, float(model.logit_scale.detach().exp())


def constant_views(*colours) -> np.ndarray:
    """[V, 3, 80, 80] float32 views of flat colours."""
    return np.stack([np.broadcast_to(np.asarray(c, np.float32)[:, None, None], (3, 80, 80)) for c in colours])


def to_uint8_hwc(views: np.ndarray) -> np.ndarray:
    return np.rint(views * 255).astype(np.uint8).transpose(0, 2, 3, 1)


def test_score_equals_the_formula_on_torch_embeddings(metric, reference):
    views = np.random.default_rng(0).random((4, 3, 96, 96)).astype(np.float32)
    image, text, scale = torch_embeddings(reference, to_uint8_hwc(views), PROMPT)
    mean = image.mean(0)
    expected = scale * float(mean @ text / (mean.norm() * text.norm()))
    assert metric.score(views, PROMPT) == pytest.approx(expected, rel=1e-5, abs=1e-5)


def test_views_are_averaged_before_normalising(metric, reference):
    views = constant_views((0, 0, 0), (0, 1, 1), (0, 0, 0), (0, 1, 1))  # embeddings of very different norms
    image, text, scale = torch_embeddings(reference, to_uint8_hwc(views), PROMPT)
    norms = image.norm(dim=1)
    assert float(norms.max() / norms.min()) > 3
    mean_raw = image.mean(0)
    mean_unit = (image / norms[:, None]).mean(0)
    unnormalised_first = scale * float(mean_raw @ text / (mean_raw.norm() * text.norm()))
    normalised_first = scale * float(mean_unit @ text / (mean_unit.norm() * text.norm()))
    assert abs(unnormalised_first - normalised_first) > 0.5  # the two orders are distinguishable here
    assert metric.score(views, PROMPT) == pytest.approx(unnormalised_first, rel=1e-5, abs=1e-5)


def test_logit_scale_is_read_from_the_export(metric, exported_copy):
    from morph_metrics.mvclip import MVCLIPMetric

    assert metric.logit_scale == pytest.approx(LOGIT_SCALE, rel=1e-6)
    manifest = json.loads((exported_copy / "clip.json").read_text())
    manifest["logit_scale"] *= 2
    (exported_copy / "clip.json").write_text(json.dumps(manifest))
    views = constant_views((1, 0, 0), (0, 1, 0))
    doubled = MVCLIPMetric(MVCLIPMetric.Config(model=str(exported_copy))).score(views, PROMPT)
    assert doubled == pytest.approx(2 * metric.score(views, PROMPT), rel=1e-6)


def test_preprocessing_equals_transformers_pil_processor(metric, reference):
    from morph_metrics.preprocess import pixel_values

    image = np.random.default_rng(1).integers(0, 256, (70, 100, 3), dtype=np.uint8)  # not square: resize + crop
    expected = reference[2](images=[image], return_tensors="np")["pixel_values"]
    got = pixel_values(image.transpose(2, 0, 1)[None], metric.clip.preprocessing)
    assert got.shape == (1, 3, IMAGE_SIZE, IMAGE_SIZE)
    assert np.abs(got - expected).max() <= 1e-5


def test_numpy_torch_uint8_and_pil_views_score_alike(metric):
    import torch
    from PIL import Image

    views = np.random.default_rng(2).random((4, 3, 64, 64)).astype(np.float32)
    as_uint8 = np.rint(views * 255).astype(np.uint8)
    scores = [metric.score(views, PROMPT), metric.score(torch.from_numpy(views).requires_grad_(), PROMPT),
              metric.score(as_uint8, PROMPT),
              metric.score([Image.fromarray(v.transpose(1, 2, 0)) for v in as_uint8], PROMPT)]
    assert scores == pytest.approx([scores[0]] * 4, rel=1e-6)


def test_views_on_the_0_255_scale_are_refused(metric):
    with pytest.raises(MorphError, match=r"\[0, 1\]"):
        metric.score(np.full((4, 3, 64, 64), 200.0, dtype=np.float32), PROMPT)


def test_channels_last_views_are_refused(metric):
    with pytest.raises(MorphError, match=r"\[V, 3, H, W\]"):
        metric.score(np.zeros((4, 64, 64, 3), dtype=np.float32), PROMPT)


def test_color_and_shape_helper_scores_each_set(metric):
    color = np.random.default_rng(3).random((4, 3, 64, 64)).astype(np.float32)
    shape = np.repeat(color.mean(1, keepdims=True), 3, axis=1)
    scores = metric.score_color_and_shape(color, shape, PROMPT)
    assert scores["color"] == pytest.approx(metric.score(color, PROMPT), rel=1e-5)
    assert scores["shape"] == pytest.approx(metric.score(shape, PROMPT), rel=1e-5)
    assert scores["color"] != scores["shape"]


def test_long_prompts_are_cut_like_transformers_truncation(metric, reference):
    import torch

    model, tokenizer, _ = reference
    prompt = "an old cat " * 10  # 42 tokens, beyond the tiny model's context
    with pytest.warns(UserWarning, match="tokens"):
        embed = metric.embed_texts([prompt])[0]
    with torch.no_grad():
        inputs = tokenizer([prompt], truncation=True, max_length=CONTEXT_LENGTH, return_tensors="pt")
        expected = model.get_text_features(**inputs).pooler_output[0].numpy()
    assert np.abs(embed - expected).max() <= 1e-5


def test_scoring_does_not_import_torch(exported_clip):
    code = (
        "import sys, numpy as np\n"
        "from morph_metrics.mvclip import MVCLIPMetric\n"
        f"m = MVCLIPMetric(MVCLIPMetric.Config(model={str(exported_clip)!r}))\n"
        "s = m.score(np.full((4, 3, 64, 64), 0.5, np.float32), 'a cat')\n"
        "assert 'torch' not in sys.modules, 'torch was imported'\n"
        "print(s)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert np.isfinite(float(proc.stdout))


# ---- a missing or mismatched model folder ------------------------------------------------------

def make(folder):
    from morph_metrics.mvclip import MVCLIPMetric

    return MVCLIPMetric(MVCLIPMetric.Config(model=str(folder)))


def test_missing_folder_names_the_export_command(tmp_path):
    with pytest.raises(WeightsNotFoundError, match="morph metric export-clip") as info:
        make(tmp_path / "nowhere")
    assert "nowhere" in str(info.value)


def test_default_folder_is_the_morph_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MORPH_CACHE_DIR", str(tmp_path))
    with pytest.raises(WeightsNotFoundError, match="vit-b-32"):
        make("")
    assert not (tmp_path / "clip" / "vit-b-32").exists()  # nothing created that would block an export there


def test_missing_manifest(exported_copy):
    (exported_copy / "clip.json").unlink()
    with pytest.raises(WeightsNotFoundError, match="clip.json is missing"):
        make(exported_copy)


def test_missing_tokenizer(exported_copy):
    (exported_copy / "tokenizer.json").unlink()
    with pytest.raises(WeightsNotFoundError, match="tokenizer.json"):
        make(exported_copy)


def test_swapped_towers(exported_copy):
    image, text = exported_copy / "image_tower.onnx", exported_copy / "text_tower.onnx"
    image.rename(exported_copy / "tmp.onnx")
    text.rename(image)
    (exported_copy / "tmp.onnx").rename(text)
    with pytest.raises(CheckpointError, match="not a CLIP image tower") as info:
        make(exported_copy)
    assert "swapped" in str(info.value)


def test_text_tower_replaced_by_an_image_tower(exported_copy):
    (exported_copy / "text_tower.onnx").write_bytes((exported_copy / "image_tower.onnx").read_bytes())
    with pytest.raises(CheckpointError, match="not a CLIP text tower"):
        make(exported_copy)


def test_corrupt_tower(exported_copy):
    (exported_copy / "image_tower.onnx").write_bytes(b"not an onnx model")
    with pytest.raises(CheckpointError, match="onnxruntime cannot load"):
        make(exported_copy)


@pytest.mark.parametrize("edit, message", [
    (lambda m: m.update(format="something-else"), "not a morph-clip-onnx manifest"),
    (lambda m: m.update(format_version=99), "format_version 99"),
    (lambda m: m.update(embed_dim=512), "embed_dim=512"),
    (lambda m: m.pop("logit_scale"), "logit_scale"),
])
def test_mismatched_manifest(exported_copy, edit, message):
    manifest = json.loads((exported_copy / "clip.json").read_text())
    edit(manifest)
    (exported_copy / "clip.json").write_text(json.dumps(manifest))
    with pytest.raises(CheckpointError, match=message):
        make(exported_copy)


def test_cuda_without_provider_is_a_config_error(exported_clip):
    import onnxruntime

    from morph_metrics.mvclip import MVCLIPMetric

    if "CUDAExecutionProvider" in onnxruntime.get_available_providers():
        pytest.skip("this onnxruntime has CUDA")
    with pytest.raises(ConfigError, match="onnxruntime-gpu"):
        MVCLIPMetric(MVCLIPMetric.Config(model=str(exported_clip), device="cuda"))
