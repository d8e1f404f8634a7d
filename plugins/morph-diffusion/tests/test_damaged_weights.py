"""Damaged weight files and folders through the real CLI: exit 1, one line naming the file and a fix
that works, no traceback, the user's files unchanged — and nothing loads or is written first."""

from __future__ import annotations

import json
import shutil

import pytest

from morph.registry import register_plugin, unregister_plugin
from morph.testing.tiny_prior import TinyPrior
from morph_cli.testing import folder_hash, morph, one_line

RUN = ["--geom", "tiny", "-p", "a house", "-n", "1", "--device", "cpu", "schedule.low_resolution=32",
       "schedule.high_resolution=32", "appearance.log2_table_size=12", "run.texture_resolution=32",
       "run.turntable_resolution=32", "run.preview_every=0"]


@pytest.fixture(autouse=True)
def tiny_geometry(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    register_plugin("geometry", TinyPrior)
    yield
    unregister_plugin("geometry", TinyPrior.name)


def error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("error:") == 1, err
    return one_line(err[err.index("error:") + len("error: "):])


def mvdream_args(tiny_models, model) -> list:
    return ["--diffusion", "mvdream", "--diffusion-path", model, f"diffusion.text_encoder={tiny_models.sd21_text}",
            f"diffusion.unet_config={tiny_models.mvdream_unet_config}"]


def test_a_model_index_that_is_a_json_list(monkeypatch, capsys, tmp_path, tiny_models):
    folder = shutil.copytree(tiny_models.sd15, tmp_path / "sd15")
    (folder / "model_index.json").write_text("[]\n")
    before = folder_hash(folder)
    assert morph(monkeypatch, "run", *RUN, "--diffusion", "sd15", "--diffusion-path", folder, "-o", tmp_path / "r") == 1
    assert error_line(capsys) == (
        f"{folder / 'model_index.json'} in the diffusers folder {folder} holds a JSON list, not an object of "
        f"settings; restore it from the model's download (e.g. `hf download "
        f"stable-diffusion-v1-5/stable-diffusion-v1-5`) or pass another folder")
    assert folder_hash(folder) == before and not (tmp_path / "r").exists()
    shutil.copy(tiny_models.sd15 / "model_index.json", folder / "model_index.json")  # the fix: restore it
    assert morph(monkeypatch, "run", *RUN, "--diffusion", "sd15", "--diffusion-path", folder, "-o", tmp_path / "r") == 0


@pytest.mark.parametrize("content", [bytes(range(256)) * 20, b"hello, this is not a checkpoint"])
def test_garbage_safetensors_given_to_mvdream(monkeypatch, capsys, tmp_path, tiny_models, content):
    path = tmp_path / "model.safetensors"
    path.write_bytes(content)
    assert morph(monkeypatch, "run", *RUN, *mvdream_args(tiny_models, path), "-o", tmp_path / "r") == 1
    line = error_line(capsys)
    assert line.startswith(f"{path} ({len(content)} bytes) is not a readable .safetensors file (")
    assert line.endswith("): it is damaged, cut short or not safetensors; download it again (the official "
                         "sd-v2.1-base-4view.pt is at https://huggingface.co/MVDream/MVDream)")
    assert path.read_bytes() == content and not (tmp_path / "r").exists()


def test_a_truncated_mvdream_pt_is_not_told_to_convert(monkeypatch, capsys, tmp_path, tiny_models):
    path = tmp_path / "sd-v2.1-base-4view.pt"
    size = tiny_models.mvdream_checkpoint.stat().st_size // 2
    path.write_bytes(tiny_models.mvdream_checkpoint.read_bytes()[:size])
    assert morph(monkeypatch, "run", *RUN, *mvdream_args(tiny_models, path), "-o", tmp_path / "r") == 1
    line = error_line(capsys)
    assert line == (f"{path} ({size} bytes) is not a complete torch checkpoint (no zip directory at its end: a "
                    f"download cut short, or another kind of file); download it again (the official "
                    f"sd-v2.1-base-4view.pt is at https://huggingface.co/MVDream/MVDream)")
    assert "convert" not in line
    shutil.copy(tiny_models.mvdream_checkpoint, path)  # the fix: a complete download
    assert morph(monkeypatch, "run", *RUN, *mvdream_args(tiny_models, path), "-o", tmp_path / "r") == 0


@pytest.mark.parametrize("suffix", [".safetensors", ".ckpt"])
def test_a_damaged_single_file_is_reported_before_its_hub_configs(monkeypatch, capsys, tmp_path, tiny_models,
                                                                  suffix):
    """Offline and without diffusion.config the configs are missing too; the damage is what to fix first."""
    path = tmp_path / f"merged{suffix}"
    source = tiny_models.sd15_single.read_bytes()
    path.write_bytes(source[:len(source) // 2])
    assert morph(monkeypatch, "run", *RUN, "--diffusion", "sd15", "--diffusion-path", path, "-o", tmp_path / "r") == 1
    line = error_line(capsys)
    assert line.startswith(f"{path} ({len(source) // 2} bytes) is not ")
    assert "component configs" not in line and "Hugging Face cache" not in line
    assert line.endswith("download it again")


def test_a_damaged_json_in_the_text_encoder_folder(monkeypatch, capsys, tmp_path, tiny_models):
    text = shutil.copytree(tiny_models.sd21_text, tmp_path / "sd21-text")
    (text / "text_encoder" / "config.json").write_text('{"hidden_size": 48,')  # cut short
    args = mvdream_args(tiny_models, tiny_models.mvdream_checkpoint)
    args = [a if not str(a).startswith("diffusion.text_encoder=") else f"diffusion.text_encoder={text}" for a in args]
    assert morph(monkeypatch, "run", *RUN, *args, "-o", tmp_path / "r") == 1
    line = error_line(capsys)
    assert line.startswith(f"{text / 'text_encoder' / 'config.json'} in the text-encoder folder {text} is not "
                           f"valid JSON (")
    assert line.endswith("restore it from the model's download (e.g. `morph weights fetch mvdream`) or pass "
                         "another folder")
    json.loads((tiny_models.sd21_text / "text_encoder" / "config.json").read_text())  # the source is intact


def test_a_damaged_diffusion_path_is_named_before_a_missing_text_encoder(monkeypatch, capsys, tmp_path, tiny_models):
    """The file the user gave is checked first: fetching the text encoder would not mend it."""
    path = tmp_path / "sd-v2.1-base-4view.pt"
    size = tiny_models.mvdream_checkpoint.stat().st_size // 2
    path.write_bytes(tiny_models.mvdream_checkpoint.read_bytes()[:size])
    args = ["--diffusion", "mvdream", "--diffusion-path", path, f"diffusion.text_encoder={tmp_path / 'no-such-text'}",
            f"diffusion.unet_config={tiny_models.mvdream_unet_config}"]
    assert morph(monkeypatch, "run", *RUN, *args, "-o", tmp_path / "r") == 1
    assert error_line(capsys) == (
        f"{path} ({size} bytes) is not a complete torch checkpoint (no zip directory at its end: a download cut "
        f"short, or another kind of file); download it again (the official sd-v2.1-base-4view.pt is at "
        f"https://huggingface.co/MVDream/MVDream)")
    assert not (tmp_path / "r").exists()
