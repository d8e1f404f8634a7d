"""The prior file: round trip of every attribute, and clear errors for files that are not priors."""

from __future__ import annotations

import json

import pytest
import torch
from safetensors.torch import load_file, save_file

from morph.errors import PriorFileError
from morph.prior import build_linear_model, load_prior, save_prior
from morph.testing.tiny_prior import make_tiny_linear_model


@pytest.fixture
def prior_file(tmp_path):
    return save_prior(tmp_path / "tiny.safetensors", make_tiny_linear_model())


def test_round_trip_keeps_every_attribute(prior_file):
    original, loaded = make_tiny_linear_model(), load_prior(prior_file)
    for name in ("mean", "basis", "lower", "upper", "joint_mean", "joint_basis"):
        assert torch.equal(getattr(loaded, name), getattr(original, name)), name
    a, b = original.topology, loaded.topology
    for name in ("triangles", "polygon_sizes", "polygon_vertices", "uvs", "polygon_uvs", "triangle_uvs",
                 "triangle_polygon", "skin_joints", "skin_weights", "expression_deltas"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name
    assert (b.joint_names, b.joint_parents, b.expression_names) == (a.joint_names, a.joint_parents, a.expression_names)
    assert {k: v.tolist() for k, v in b.vertex_groups.items()} == {k: v.tolist() for k, v in a.vertex_groups.items()}
    assert loaded.metadata["name"] == "tiny"


def test_builder_metadata_survives(tmp_path):
    from .conftest import house_shapes

    model = build_linear_model(house_shapes(), num_components=3, name="house")
    loaded = load_prior(save_prior(tmp_path / "house.safetensors", model))
    assert loaded.metadata["explained_variance"] == model.metadata["explained_variance"]
    assert loaded.metadata["basis_units"] == "orthonormal" and loaded.metadata["name"] == "house"


def test_groups_sliced_from_one_tensor_can_be_saved(tmp_path):
    model = make_tiny_linear_model()
    bottom = model.topology.vertex_groups["bottom"]
    model.topology.vertex_groups["first"] = bottom[:1]  # shares storage with "bottom"
    assert load_prior(save_prior(tmp_path / "g.safetensors", model)).topology.vertex_groups["first"].tolist() == [0]


def test_truncated_file(prior_file):
    data = prior_file.read_bytes()
    prior_file.write_bytes(data[: len(data) // 2])
    with pytest.raises(PriorFileError, match="may be truncated"):
        load_prior(prior_file)


def test_foreign_safetensors_file(tmp_path):
    path = tmp_path / "weights.safetensors"
    save_file({"w": torch.zeros(2)}, str(path), metadata={"format": "pt"})
    with pytest.raises(PriorFileError, match="not a morph prior \\(format='pt'\\)"):
        load_prior(path)


def test_not_a_safetensors_file(tmp_path):
    path = tmp_path / "mesh.safetensors"
    path.write_text("v 0 0 0\n")
    with pytest.raises(PriorFileError, match="not a readable morph prior file"):
        load_prior(path)


def test_future_format_version(prior_file, tmp_path):
    tensors = load_file(str(prior_file))
    from safetensors import safe_open

    with safe_open(str(prior_file), framework="pt") as handle:
        header = dict(handle.metadata())
    header["format_version"] = "99"
    future = tmp_path / "future.safetensors"
    save_file(tensors, str(future), metadata=header)
    with pytest.raises(PriorFileError, match="format version 99; .*upgrade morph"):
        load_prior(future)


def test_missing_tensors_and_fields(prior_file, tmp_path):
    from safetensors import safe_open

    tensors = load_file(str(prior_file))
    with safe_open(str(prior_file), framework="pt") as handle:
        header = dict(handle.metadata())
    del tensors["basis"]
    info = json.loads(header["json"])
    del info["joint_names"]
    header["json"] = json.dumps(info)
    damaged = tmp_path / "damaged.safetensors"
    save_file(tensors, str(damaged), metadata=header)
    with pytest.raises(PriorFileError, match="lacks basis, joint_names"):
        load_prior(damaged)


def test_missing_file(tmp_path):
    with pytest.raises(PriorFileError, match="does not exist; build one with `morph prior build`"):
        load_prior(tmp_path / "absent.safetensors")


@pytest.mark.slow  # two fresh processes import torch
def test_content_digest_is_the_same_for_the_same_prior_written_twice(tmp_path):
    import subprocess
    import sys

    from morph.prior import prior_digest

    code = ("import sys; from morph.prior import save_prior; from morph.testing.tiny_prior import "
            "make_tiny_linear_model; save_prior(sys.argv[1], make_tiny_linear_model())")
    paths = [tmp_path / "a.safetensors", tmp_path / "b.safetensors"]
    for path in paths:  # separate processes: safetensors orders its header differently in each
        subprocess.run([sys.executable, "-c", code, str(path)], check=True)
    assert prior_digest(paths[0]) == prior_digest(paths[1])
    resaved = save_prior(tmp_path / "c.safetensors", load_prior(paths[0]))
    assert prior_digest(resaved) == prior_digest(paths[0])
    other = make_tiny_linear_model(seed=1)
    assert prior_digest(save_prior(tmp_path / "d.safetensors", other)) != prior_digest(paths[0])
