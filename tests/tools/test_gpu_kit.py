"""tools/gpu_kit.py: what the GPU-check kit carries for a target machine, and the parts it builds offline.

Planning reads this environment's installed metadata (no network); downloading the wheels needs
PyPI and is not tested here (the README's "Check on a GPU" section gives the numbers of a real
``prepare``).
"""

from __future__ import annotations

import importlib.util
import lzma
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
_spec = importlib.util.spec_from_file_location("gpu_kit", ROOT / "tools" / "gpu_kit.py")
gpu_kit = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(gpu_kit)

IMAGE = ROOT / "tools" / "cuda-image-packages.txt"


@pytest.fixture(scope="module")
def image() -> dict:
    return gpu_kit.read_have(IMAGE)


def test_the_image_list_is_read_with_names_canonical_and_known_versions(image) -> None:
    assert IMAGE.read_text().startswith("# The Python packages of the CUDA machine image")
    assert image["huggingface-hub"] == "1.33.0" and image["torch"] == "2.11.0" and image["scipy"] is None
    assert len(image) == 197


def test_a_pip_freeze_of_another_machine_is_a_package_list(tmp_path) -> None:
    freeze = tmp_path / "freeze.txt"
    freeze.write_text("Pillow==11.0.0\ntyping_extensions==4.12.2\nmylib @ file:///src/mylib\n-e git+https://x/y#egg=z\n")
    assert gpu_kit.read_have(freeze) == {"pillow": "11.0.0", "typing-extensions": "4.12.2", "mylib": None}


def test_the_kit_carries_what_the_image_lacks_and_nothing_it_has(image) -> None:
    kit = gpu_kit.plan(image, "3.12")
    carried = set(kit["carry"])
    # the project's own needs that the CUDA image does not hold
    assert {"usd-core", "diffusers", "omegaconf", "trimesh", "pygltflib", "moderngl", "glcontext"} <= carried
    assert all(info["reason"] == "the target lacks it" for info in kit["carry"].values())
    # what it holds stays there, its dependencies too; the CUDA stack is never carried
    assert not carried & {"transformers", "huggingface-hub", "numpy", "numba", "pillow", "safetensors", "peft",
                          "accelerate", "onnxruntime", "tokenizers", "typer", "rich", "pluggy", "tqdm", "pytest"}
    assert not {name for name in carried if name.startswith(("torch", "triton", "nvidia-", "kernels"))}
    assert kit["present"]["huggingface-hub"]["version"] == "1.33.0"
    assert "morph-diffusion" in kit["present"]["transformers"]["needed_by"]
    assert "prior build" in kit["left_out"]["anny"]  # only building the body prior needs it (and warp-lang)


def test_a_version_the_project_cannot_use_is_carried_with_the_reason(image) -> None:
    old_hub = {**image, "huggingface-hub": "0.20.0"}
    kit = gpu_kit.plan(old_hub, "3.12")
    hub = kit["carry"]["huggingface-hub"]
    assert hub["reason"].startswith("the target's 0.20.0 does not fit (") and "diffusers needs" in hub["reason"]
    assert "huggingface-hub" not in kit["present"]


def test_without_leaves_a_package_out_and_full_plans_for_a_bare_machine(image) -> None:
    lean = gpu_kit.plan(image, "3.12", without=("usd_core",))
    assert "usd-core" not in lean["carry"] and lean["left_out"]["usd-core"] == "left out by --without"
    bare = gpu_kit.plan({}, "3.12", full=True)
    assert {"transformers", "numpy", "huggingface-hub"} <= set(bare["carry"]) and "torch" not in bare["carry"]


def test_the_project_requirements_come_from_this_checkout() -> None:
    # not from an older install's metadata: a dependency added to a pyproject.toml is planned at once
    morph = gpu_kit._project_requirements("morph")
    assert "usd-core>=26.11" in morph and any(text.startswith("pytest") and 'extra == "test"' in text for text in morph)
    assert gpu_kit._project_requirements("morph-body") == ["morph>=0.1", "anny==0.6.2"]


def test_the_prior_is_packed_losslessly(tmp_path) -> None:
    source = tmp_path / "body-test.safetensors"
    source.write_bytes(bytes(range(256)) * 1000 + b"\0" * 100_000)
    packed = gpu_kit.pack_prior(source, tmp_path / "kit" / "cache" / "priors")
    assert packed.name == "body-test.safetensors.xz" and packed.stat().st_size < source.stat().st_size / 10
    assert lzma.decompress(packed.read_bytes()) == source.read_bytes()


@pytest.mark.slow  # six setuptools builds (~10 s)
def test_the_project_part_of_the_kit_is_small_and_holds_the_gpu_check(tmp_path) -> None:
    wheels = tmp_path / "wheels"
    gpu_kit.build_project(ROOT, wheels)
    names = sorted(path.name.split("-")[0] for path in wheels.glob("*.whl"))
    assert names == ["morph", "morph_body", "morph_diffusion", "morph_ictface", "morph_metrics", "morph_renderers"]
    assert sum(path.stat().st_size for path in wheels.glob("*.whl")) < 2 * 2**20
    with zipfile.ZipFile(next(wheels.glob("morph-0*.whl"))) as wheel:
        files = wheel.namelist()
    assert "morph/bench/gpu_check.py" in files and "morph_cli/app.py" in files
    assert not any(name.startswith("tests/") for name in files)
