"""`morph metric export-clip`: what it writes, how closely onnxruntime follows torch, and its refusals."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from morph.errors import CheckpointError, OutputExistsError, WeightsNotFoundError
from morph_cli.testing import run_cli
from morph_metrics.tiny import IMAGE_MEAN, IMAGE_SIZE, IMAGE_STD, LOGIT_SCALE

pytestmark = pytest.mark.slow  # the session fixture exports a tiny CLIP (~10 s on 2 cores)


def test_export_writes_towers_tokenizer_and_constants(exported_clip):
    manifest = json.loads((exported_clip / "clip.json").read_text())
    # .morph-folder marks the folder as morph's own, so a later --overwrite may replace it
    assert sorted(p.name for p in exported_clip.iterdir()) == [
        ".morph-folder", "clip.json", "image_tower.onnx", "text_tower.onnx", "tokenizer.json"]
    assert manifest["logit_scale"] == pytest.approx(LOGIT_SCALE, rel=1e-6)
    assert manifest["logit_scale"] == pytest.approx(np.exp(manifest["logit_scale_parameter"]), rel=1e-6)
    assert manifest["preprocessing"] == {"shortest_edge": IMAGE_SIZE, "crop_size": [IMAGE_SIZE, IMAGE_SIZE],
                                         "mean": pytest.approx(IMAGE_MEAN), "std": pytest.approx(IMAGE_STD),
                                         "resample": "bicubic"}
    assert manifest["embed_dim"] == 16
    assert manifest["export_check"]["image_max_abs_difference"] <= 1e-5
    assert manifest["export_check"]["text_max_abs_difference"] <= 1e-5


def test_towers_are_opset_17_with_dynamic_batch(exported_clip):
    import onnx

    for name in ("image_tower.onnx", "text_tower.onnx"):
        model = onnx.load(str(exported_clip / name))
        assert {o.domain: o.version for o in model.opset_import}[""] == 17
        assert model.graph.input[0].type.tensor_type.shape.dim[0].dim_param, f"{name}: batch axis is static"


def test_onnxruntime_embeddings_equal_torch(exported_clip, tiny_clip_source):
    import torch
    from transformers import CLIPModel

    from morph_metrics.folder import read_clip_folder
    from morph_metrics.towers import ClipTowers

    model = CLIPModel.from_pretrained(tiny_clip_source).eval()
    towers = ClipTowers(read_clip_folder(exported_clip), ["CPUExecutionProvider"])
    rng = np.random.default_rng(7)
    pixels = rng.standard_normal((5, 3, IMAGE_SIZE, IMAGE_SIZE)).astype(np.float32)
    prompts = ["a cat", "an old cat on a mat", "x"]
    input_ids, attention_mask = towers.tokenize(prompts)
    with torch.no_grad():
        torch_image = model.get_image_features(pixel_values=torch.from_numpy(pixels)).pooler_output.numpy()
        # each prompt alone, unpadded: padding plus attention mask must not change an embedding
        torch_text = np.concatenate([
            model.get_text_features(input_ids=torch.from_numpy(ids[mask == 1])[None]).pooler_output.numpy()
            for ids, mask in zip(input_ids, attention_mask)])
    assert np.abs(towers.image_embeds(pixels) - torch_image).max() <= 1e-5
    assert np.abs(towers.text_embeds(prompts) - torch_text).max() <= 1e-5


def test_existing_output_is_refused_without_overwrite(exported_clip, tiny_clip_source):
    before = (exported_clip / "clip.json").read_text()
    result = run_cli("metric", "export-clip", str(tiny_clip_source), str(exported_clip))
    assert isinstance(result.exception, OutputExistsError)
    assert "--overwrite" in str(result.exception)
    assert (exported_clip / "clip.json").read_text() == before


def test_failed_check_writes_nothing(tiny_clip_source, tmp_path):
    out = tmp_path / "out"
    result = run_cli("metric", "export-clip", str(tiny_clip_source), str(out), "--tolerance", "-1")
    assert isinstance(result.exception, CheckpointError)
    assert "nothing was written" in str(result.exception)
    assert list(tmp_path.iterdir()) == []


def test_missing_source_folder_is_named(tmp_path):
    result = run_cli("metric", "export-clip", str(tmp_path / "no-such-clip"), str(tmp_path / "out"))
    assert isinstance(result.exception, WeightsNotFoundError)
    assert "no-such-clip" in str(result.exception)
    assert not (tmp_path / "out").exists()


def test_folder_without_weights_is_a_clear_error(tiny_clip_source, tmp_path):
    source = tmp_path / "config-only"
    source.mkdir()
    (source / "config.json").write_text((tiny_clip_source / "config.json").read_text())
    result = run_cli("metric", "export-clip", str(source), str(tmp_path / "out"))
    assert isinstance(result.exception, WeightsNotFoundError), result.exception
    assert "config-only" in str(result.exception)


def test_cli_prints_error_without_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "morph_cli", "metric", "export-clip", str(tmp_path / "nope"),
                           str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    assert "error:" in proc.stderr and "nope" in proc.stderr
    assert "Traceback" not in proc.stderr
