"""The run folder: every file, atomic writes with run.json last, reading back, the plugin lock."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from morph.errors import MorphError, TopologyMismatchError
from morph.testing.validators import assert_valid_gltf
from morph.io.obj import read_obj
from morph.prior import box_inverse
from morph.owned_folder import MARKER_NAME
from morph.run.folder import RUN_MARKER, load_run, rebuild_prior
from morph.run.writer import plugins_lock, write_run_outputs
from morph.testing.tiny_prior import (TinyPrior, make_tiny_linear_model, registered_tiny_prior, tiny_textures,
                                      write_tiny_run)

COEFFS = torch.tensor([0.5, -0.3, 0.2, 0.1])
FILES = {"mesh.obj", "mesh.mtl", "mesh.glb", "mesh.usdc", "coefficients.json", "field.pt", "config.yaml", "plugins.lock.json",
         *(f"textures/{kind}.{tile}.png" for kind in ("albedo", "orm", "roughness", "metalness") for tile in (1001, 1002))}


@pytest.fixture(autouse=True)
def tiny():
    with registered_tiny_prior() as cls:
        yield cls


@pytest.fixture
def run(tmp_path):
    return write_tiny_run(tmp_path / "run", COEFFS)


def _files(folder):
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}


def test_every_output_is_written_and_listed_in_run_json(run):
    assert _files(run) == FILES | {RUN_MARKER, MARKER_NAME}
    manifest = json.loads((run / RUN_MARKER).read_text())
    assert manifest["status"] == "complete" and manifest["format"] == "morph-run"
    assert set(manifest["files"]) == FILES
    assert all(manifest["files"][name]["bytes"] == (run / name).stat().st_size for name in FILES)


def test_turntable_is_written_when_given(tmp_path):
    from PIL import Image

    prior = TinyPrior()
    sheet = Image.new("RGB", (8, 2), (200, 10, 10))
    write_run_outputs(tmp_path / "t", prior, COEFFS, box_inverse(COEFFS, *prior.bounds),
                      tiny_textures(prior.topology), turntable=sheet)
    assert (tmp_path / "t" / "turntable.png").is_file()
    assert "turntable.png" in json.loads((tmp_path / "t" / RUN_MARKER).read_text())["files"]


def test_coefficients_json_names_components_and_bounds(run):
    document = json.loads((run / "coefficients.json").read_text())
    prior = TinyPrior()
    assert document["prior"] == {"name": "tiny", "version": prior.version}
    assert document["num_coefficients"] == 4
    assert list(document["coefficients"]) == ["pc1", "pc2", "pc3", "pc4"]
    assert document["coefficients"]["pc2"] == -0.3  # shortest decimal of the float32 value
    assert document["bounds"]["pc1"] == [-2.0, 3.0]
    z = torch.tensor(list(document["z"].values()))
    assert torch.allclose(prior.bounds[0] + (prior.bounds[1] - prior.bounds[0]) * torch.sigmoid(z), COEFFS, atol=1e-6)


def test_regenerating_from_the_folder_reproduces_the_mesh(run):
    record = load_run(run)
    prior = rebuild_prior(record)
    verts = prior.vertices(record.coefficients[None])[0].numpy()
    assert np.allclose(read_obj(run / "mesh.obj").world_vertices().astype(np.float32), verts, atol=1e-6)


def test_load_run_reads_back_what_was_written(run):
    record = load_run(run)
    assert record.prior_name == "tiny" and record.num_coefficients == 4
    assert torch.equal(record.coefficients, COEFFS)
    expected = tiny_textures(TinyPrior().topology)
    assert set(record.textures) == {1001, 1002}
    assert all(np.array_equal(record.textures[t], expected[t]) for t in expected)
    assert record.config.geometry.name == "tiny" and record.lock["plugins"]["geometry"]["name"] == "tiny"
    assert record.field_path is not None


def test_obj_of_a_run_loads_textured_in_trimesh(run):
    import trimesh

    scene = trimesh.load(run / "mesh.obj")
    expected = tiny_textures(TinyPrior().topology)
    assert sorted(scene.geometry) == ["udim_1001", "udim_1002"]
    for name, mesh in scene.geometry.items():
        image = np.asarray(mesh.visual.material.image.convert("RGB"))
        assert np.array_equal(image, expected[int(name.split("_")[1])])


def test_glb_of_a_run_is_valid(run):
    report = assert_valid_gltf(run / "mesh.glb", skip=True)


def test_failure_mid_write_leaves_no_marker_and_no_partial_file(run):
    prior = TinyPrior()
    unpicklable = {"weights": torch.zeros(2), "callback": lambda: None}  # torch.save fails on it
    with pytest.raises(Exception):
        write_run_outputs(run, prior, COEFFS, box_inverse(COEFFS, *prior.bounds), tiny_textures(prior.topology),
                          unpicklable, OmegaConf.create({"geometry": {"name": "tiny"}}))
    assert not (run / RUN_MARKER).exists()  # the old "complete" marker went first
    assert not [p for p in run.rglob("*") if p.name.startswith(".tmp-")]
    assert torch.load(run / "field.pt", weights_only=True)  # the previous field.pt is intact, not truncated
    with pytest.raises(MorphError, match="incomplete"):
        load_run(run)


def test_bad_inputs_are_refused_before_anything_is_written(tmp_path):
    prior = TinyPrior()
    z = box_inverse(COEFFS, *prior.bounds)
    with pytest.raises(TopologyMismatchError, match="3 values; the prior has 4"):
        write_run_outputs(tmp_path / "a", prior, COEFFS[:3], z, tiny_textures(prior.topology))
    with pytest.raises(MorphError, match=r"UDIM tiles \[1002\]"):
        write_run_outputs(tmp_path / "b", prior, COEFFS, z, {1001: np.zeros((4, 4, 3), np.uint8)})
    assert list(tmp_path.iterdir()) == []


def test_missing_incomplete_and_garbled_folders_say_what_is_wrong(tmp_path, run):
    with pytest.raises(MorphError, match="does not exist"):
        load_run(tmp_path / "nope")
    (tmp_path / "half").mkdir()
    with pytest.raises(MorphError, match=r"incomplete \(no run.json\).*--resume"):
        load_run(tmp_path / "half")
    (run / "mesh.glb").write_bytes(b"trunc")
    with pytest.raises(MorphError, match="mesh.glb has changed size"):
        load_run(run)
    (run / "coefficients.json").write_text("{not json")
    with pytest.raises(MorphError, match="coefficients.json is not valid JSON"):
        load_run(run, require_complete=False)
    (run / "coefficients.json").write_text(json.dumps({"num_coefficients": 4, "prior": {"name": "tiny"}}))
    with pytest.raises(MorphError, match="coefficients.json lacks or garbles 'coefficients'"):
        load_run(run, require_complete=False)


def test_a_changed_prior_version_warns_and_a_changed_k_fails(run):
    class UpgradedTiny(TinyPrior):
        def load_model(self, config):
            return make_tiny_linear_model(config.seed), "upgraded"

    with registered_tiny_prior(UpgradedTiny, name="tiny"):
        with pytest.warns(UserWarning, match="installed one is version upgraded"):
            rebuild_prior(load_run(run))

    class WiderTiny(TinyPrior):
        def load_model(self, config):
            model = make_tiny_linear_model(config.seed)
            model.basis, model.lower, model.upper = model.basis[:3], model.lower[:3], model.upper[:3]
            model.joint_basis = model.joint_basis[:3]
            return model, "k3"

    with registered_tiny_prior(WiderTiny, name="tiny"):
        with pytest.raises(TopologyMismatchError, match="4 coefficients but the installed prior 'tiny' has 3"):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                rebuild_prior(load_run(run))


def test_the_prior_is_rebuilt_with_the_runs_geometry_config(tmp_path):
    prior = TinyPrior(TinyPrior.Config(seed=5))
    folder = write_tiny_run(tmp_path / "s5", COEFFS, prior=prior)
    rebuilt = rebuild_prior(load_run(folder))
    assert rebuilt.config.seed == 5 and rebuilt.version == prior.version


def test_plugins_lock_records_plugins_versions_and_seed():
    config = OmegaConf.create({"geometry": {"name": "tiny"}, "diffusion": {"name": "no-such-diffusion"},
                               "run": {"seed": 42}})
    lock = plugins_lock(config)
    assert lock["seed"] == 42 and lock["torch"] == torch.__version__ and "cuda" in lock
    assert lock["plugins"]["geometry"]["distribution"] == "<registered in code>"
    assert lock["plugins"]["geometry"]["target"].endswith(":TinyPrior")
    assert lock["plugins"]["diffusion"] == {"name": "no-such-diffusion", "error": "not installed"}
