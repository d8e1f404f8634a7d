"""`morph doctor` reports what this machine has and lacks; `morph list-plugins NAME` shows one plugin."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from omegaconf import OmegaConf

# each test starts morph in a subprocess that imports torch (and diffusers, moderngl): ~8 s apiece
pytestmark = pytest.mark.slow


def _morph(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "morph_cli", *args], capture_output=True, text=True,
                          env=dict(os.environ, COLUMNS="200"))


@pytest.fixture(scope="module")
def doctor():
    result = _morph("doctor", "--json")
    assert result.returncode == 0, result.stderr
    return {check["name"]: check for check in json.loads(result.stdout)}


def test_doctor_reports_each_item_with_a_fix_where_missing(doctor):
    import torch

    assert doctor["torch"]["status"] == "ok" and torch.__version__ in doctor["torch"]["detail"]
    assert doctor["CUDA"]["status"] == ("ok" if torch.cuda.is_available() else "missing")
    names = set(doctor)
    assert {"OpenGL/EGL (moderngl renderer)", "glTF validator", "Ray"} <= names
    assert any(name.startswith("prior") for name in names)  # a cached prior, or the empty cache
    assert {"weights: sd15 pipeline", "weights: mvdream checkpoint", "weights: mvdream tokenizer",
            "weights: mvdream text encoder", "weights: mvclip (ONNX CLIP)"} <= names  # contributed by the plugins' doctor hooks
    for check in doctor.values():
        assert check["status"] in ("ok", "missing") and check["detail"]
        assert bool(check["fix"]) == (check["status"] == "missing"), check


def test_doctor_reads_the_gl_renderer_string_of_this_machine(doctor):
    from morph.registry import get_plugin_class
    from morph.errors import MorphError

    cls = get_plugin_class("renderer", "moderngl")
    try:
        expected = cls(cls.Config()).gl_renderer
    except MorphError:
        assert doctor["OpenGL/EGL (moderngl renderer)"]["status"] == "missing"
        return
    assert doctor["OpenGL/EGL (moderngl renderer)"] == {
        "name": "OpenGL/EGL (moderngl renderer)", "status": "ok", "ok": True,
        "detail": f"GL_RENDERER {expected}", "fix": ""}


def test_doctor_finds_weights_in_the_hub_cache(tmp_path):
    """Files in the Hub cache layout (what `hf download` leaves) turn the sd15 line ok; the same lookups
    as `morph weights list`."""
    from morph_diffusion.sd_loading import SD15_FILES

    snapshot = tmp_path / "hub" / "models--stable-diffusion-v1-5--stable-diffusion-v1-5" / "snapshots" / "abc"
    for name in SD15_FILES:
        (snapshot / name.replace("*", "vocab.json")).parent.mkdir(parents=True, exist_ok=True)
        (snapshot / name.replace("*", "vocab.json")).write_text("{}")
    (snapshot.parents[1] / "refs").mkdir()
    (snapshot.parents[1] / "refs" / "main").write_text("abc")
    result = subprocess.run([sys.executable, "-m", "morph_cli", "doctor", "--json"], capture_output=True,
                            text=True, env=dict(os.environ, HF_HUB_CACHE=str(tmp_path / "hub")))
    checks = {check["name"]: check for check in json.loads(result.stdout)}
    assert checks["weights: sd15 pipeline"]["status"] == "ok"
    assert checks["weights: mvdream checkpoint"]["status"] == "missing"
    assert "morph weights fetch mvdream" in checks["weights: mvdream checkpoint"]["fix"]


def test_list_plugins_name_shows_description_and_default_config():
    result = _morph("list-plugins", "mvdream")
    assert result.returncode == 0, result.stderr
    assert "diffusion:mvdream — MVDream multi-view diffusion" in result.stdout
    yaml_text = result.stdout[result.stdout.index("# default config"):]
    defaults = OmegaConf.create(yaml_text)
    assert defaults.model == "MVDream/MVDream" and defaults.dtype == "auto"
    assert "gradient_checkpointing: false  # recompute the VAE encoder" in yaml_text


def test_list_plugins_name_json_and_errors():
    data = json.loads(_morph("list-plugins", "torch", "--kind", "renderer", "--json").stdout)
    assert data["kind"] == "renderer" and data["distribution"] == "morph-renderers" and "config" in data
    typo = _morph("list-plugins", "mvdrem")
    assert typo.returncode == 1 and "did you mean 'mvdream'" in typo.stderr
    wrong_kind = _morph("list-plugins", "torch", "--kind", "geometry")
    assert wrong_kind.returncode == 1 and "no geometry plugin named 'torch'" in wrong_kind.stderr


def test_doctor_checks_the_weights_a_config_names(tmp_path):
    (tmp_path / "sd15").mkdir()
    result = _morph("doctor", "--json", "diffusion.name=sd15", f"diffusion.model={tmp_path / 'sd15'}",
                    f"metric.model={tmp_path / 'no-clip'}")
    assert result.returncode == 0, result.stderr
    checks = {check["name"]: check for check in json.loads(result.stdout)}
    assert checks["weights: sd15 pipeline"]["status"] == "ok"
    assert str(tmp_path / "sd15") in checks["weights: sd15 pipeline"]["detail"]
    assert not any("mvdream" in name for name in checks)  # only the selected prior's weights
    clip = checks["weights: mvclip (ONNX CLIP)"]
    assert clip["status"] == "missing" and str(tmp_path / "no-clip") in clip["fix"]
