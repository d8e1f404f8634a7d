"""``morph prior build|info|fetch`` as a user runs them."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from morph.prior import load_prior
from morph.testing.tiny_prior import TinyPrior, registered_tiny_prior
from morph_cli.app import app

from .conftest import NUM_SHAPES, RANK, house_shapes


class SampledHouse(TinyPrior):
    """The tiny prior plus a sampler, as a third party would offer one."""

    name = "sampledhouse"

    @classmethod
    def sample_shapes(cls, num_shapes, seed, progress=None):
        return house_shapes(num_shapes=num_shapes, seed=seed)


def _invoke(*args):
    result = CliRunner().invoke(app, list(args))
    assert result.exit_code == 0, (result.output, result.exception)
    return result


def test_build_from_folder_then_info_json(shape_folder, tmp_path):
    output = tmp_path / "house.safetensors"
    _invoke("prior", "build", str(shape_folder), "-o", str(output), "-k", "3", "--name", "house")
    info = json.loads(_invoke("prior", "info", str(output), "--json").stdout)
    assert (info["vertices"], info["triangles"], info["quads"], info["polygon_triangles"]) == (9, 14, 5, 4)
    assert info["uvs"] == 19 and info["udim_tiles"] == [1001, 1002]
    assert info["num_coefficients"] == 3 and len(info["bounds"]["lower"]) == 3
    assert info["name"] == "house" and info["num_shapes"] == NUM_SHAPES and info["basis"] == "pca"
    assert 0 < info["variance_explained"] <= 1
    assert info["joints"] == 0 and info["max_skin_influences"] == 0  # OBJ files carry no rig


def test_info_table_prints_counts(shape_folder, tmp_path):
    output = tmp_path / "house.safetensors"
    _invoke("prior", "build", str(shape_folder), "-o", str(output), "-k", "2")
    table = _invoke("prior", "info", str(output)).stdout
    assert "udim_tiles" in table and "[1001, 1002]" in table and "variance_explained" in table


def test_build_from_a_plugin_sampler_with_raw_basis(tmp_path):
    output = tmp_path / "raw.safetensors"
    with registered_tiny_prior(SampledHouse):
        result = _invoke("prior", "build", "sampler:sampledhouse", "-o", str(output), "-k", "6",
                         "--basis", "raw", "--num-shapes", "6", "--seed", "3", "--json")
    info = json.loads(result.stdout)
    assert info["basis"] == "raw" and info["num_coefficients"] == 6 and info["joints"] == 10
    model = load_prior(output)
    assert model.metadata["sampler"] == "sampledhouse" and model.metadata["seed"] == 3
    assert model.metadata["num_shapes"] == 6


def test_info_of_a_plugin_by_name():
    with registered_tiny_prior():
        info = json.loads(_invoke("prior", "info", "tiny", "--json").stdout)
    assert info["plugin"] == "tiny" and info["vertices"] == 9 and info["joints"] == 10
    assert info["max_skin_influences"] == 9 and info["expressions"] == 2


def test_fetch_without_a_fetch_method_is_a_clear_error():
    with registered_tiny_prior():
        result = CliRunner().invoke(app, ["prior", "fetch", "tiny"])
    assert result.exit_code != 0
    assert "geometry plugin 'tiny' has nothing to fetch" in str(result.exception)


@pytest.mark.parametrize("extra", [["-k", str(RANK + 1)]])
def test_bad_k_prints_one_message_without_traceback(shape_folder, tmp_path, extra):
    output = tmp_path / "never.safetensors"
    result = subprocess.run([sys.executable, "-m", "morph_cli", "prior", "build", str(shape_folder),
                             "-o", str(output), *extra], capture_output=True, text=True)
    assert result.returncode == 1
    assert f"-k {RANK + 1} is more than the data allows" in result.stderr
    assert "Traceback" not in result.stderr and not output.exists()
