"""The 3DMM builder: PCA + AABB facts, joints through the PCA, ablation switches, bad input."""

from __future__ import annotations

import os

import pytest
import torch

from morph.errors import ConfigError, InvalidMeshError, PluginError, TopologyMismatchError
from morph.prior import (LinearPrior, ShapeSet, box_activation, build_linear_model, build_prior, load_prior,
                         project_shapes, reconstruction_error, shapes_from_obj_folder, z_init)

from .conftest import NUM_SHAPES, RANK, house_shapes, write_shape_folder


def test_pca_mean_orthonormal_basis_and_aabb(shapes):
    model = build_linear_model(shapes, num_components=RANK)
    assert torch.allclose(model.mean.double(), shapes.vertices.mean(dim=0), atol=1e-6)
    basis = model.basis.double().reshape(RANK, -1)
    assert torch.allclose(basis @ basis.T, torch.eye(RANK, dtype=torch.float64), atol=1e-5)
    coeffs = project_shapes(model, shapes.vertices)
    assert torch.allclose(coeffs.min(dim=0).values, model.lower, atol=1e-5)
    assert torch.allclose(coeffs.max(dim=0).values, model.upper, atol=1e-5)
    assert bool((model.lower < 0).all() and (model.upper > 0).all())
    ratios = model.metadata["explained_variance"]
    assert ratios == sorted(ratios, reverse=True)
    assert model.metadata["explained_variance_total"] == pytest.approx(1.0, abs=1e-6)  # rank-5 data, K = 5


def test_full_rank_reconstructs_every_shape_and_its_joints(shapes):
    model = build_linear_model(shapes, num_components=RANK)
    assert reconstruction_error(model, shapes.vertices)["max_mm"] < 1e-3
    prior = LinearPrior(model=model)
    coeffs = project_shapes(model, shapes.vertices)
    assert torch.allclose(prior.joints(coeffs).double(), shapes.joints, atol=1e-6)


def test_truncation_leaves_the_tail_as_error(shapes):
    full = reconstruction_error(build_linear_model(shapes, num_components=RANK), shapes.vertices)
    truncated = build_linear_model(shapes, num_components=2)
    error = reconstruction_error(truncated, shapes.vertices)
    assert error["mean_mm"] > 100 * full["mean_mm"] and error["mean_mm"] > 0.1
    assert truncated.metadata["explained_variance_total"] < 1.0


def test_z_init_gives_the_mean_and_any_z_stays_in_the_box(shapes):
    prior = LinearPrior(model=build_linear_model(shapes, num_components=RANK))
    lower, upper = prior.bounds
    start = box_activation(z_init(lower, upper), lower, upper)
    assert torch.allclose(prior.vertices(start[None])[0], prior.model.mean, atol=1e-7)
    z = torch.randn(64, RANK) * torch.logspace(-1, 6, 64)[:, None]
    coeffs = box_activation(z, lower, upper)
    assert bool(((coeffs >= lower) & (coeffs <= upper)).all())


def test_sigma_units_scale_coefficients_to_standard_deviations(shapes):
    model = build_linear_model(shapes, num_components=RANK, sigma_units=True)
    coeffs = project_shapes(model, shapes.vertices)
    assert torch.allclose(coeffs.std(dim=0), torch.ones(RANK), atol=1e-4)
    assert model.metadata["basis_units"] == "sigma"
    assert reconstruction_error(model, shapes.vertices)["max_mm"] < 1e-3


def test_raw_basis_ablation_spans_the_difference_vectors(shapes):
    model = build_linear_model(shapes, num_components=NUM_SHAPES, basis="raw")
    assert torch.equal(model.lower, torch.zeros(NUM_SHAPES)) and torch.equal(model.upper, torch.ones(NUM_SHAPES))
    prior = LinearPrior(model=model)
    one_hot = torch.eye(NUM_SHAPES)[3:4]
    assert torch.allclose(prior.vertices(one_hot)[0].double(), shapes.vertices[3], atol=1e-6)
    assert torch.allclose(prior.joints(one_hot)[0].double(), shapes.joints[3], atol=1e-6)
    assert model.metadata["basis"] == "raw" and model.metadata["explained_variance"] is None


def test_deterministic_component_signs(shapes):
    first = build_linear_model(shapes, num_components=3)
    again = build_linear_model(house_shapes(), num_components=3)
    assert torch.equal(first.basis, again.basis)


@pytest.mark.parametrize("k, message", [(RANK + 1, f"span {RANK} independent directions"), (0, ">= 1")])
def test_k_larger_than_the_data_allows(shapes, k, message):
    with pytest.raises(ConfigError, match=message):
        build_linear_model(shapes, num_components=k)


def test_raw_basis_k_limited_by_shape_count(shapes):
    with pytest.raises(ConfigError, match=f"one vector per shape \\({NUM_SHAPES}\\)"):
        build_linear_model(shapes, num_components=NUM_SHAPES + 1, basis="raw")


def test_unknown_basis(shapes):
    with pytest.raises(ConfigError, match="unknown basis 'ica'"):
        build_linear_model(shapes, basis="ica")


def test_non_finite_shape_is_named(shapes):
    shapes.vertices[4, 2, 1] = float("nan")
    with pytest.raises(InvalidMeshError, match="house04.obj has non-finite"):
        build_linear_model(shapes, num_components=2)


def test_one_shape_is_not_a_prior(shapes):
    single = ShapeSet(shapes.vertices[:1], shapes.topology)
    with pytest.raises(InvalidMeshError, match="at least 2 shapes"):
        build_linear_model(single, num_components=1)


# From a folder of OBJ files to a prior file


def test_build_from_obj_folder_round_trips(shape_folder, shapes, tmp_path):
    output = tmp_path / "out" / "house.safetensors"
    model = build_prior(str(shape_folder), output, num_components=RANK)
    loaded = load_prior(output)
    assert torch.equal(loaded.basis, model.basis)
    topo = loaded.topology
    assert torch.equal(topo.polygon_sizes, shapes.topology.polygon_sizes)
    assert torch.equal(topo.polygon_vertices, shapes.topology.polygon_vertices)
    assert torch.equal(topo.polygon_uvs, shapes.topology.polygon_uvs)
    assert torch.equal(topo.triangles, shapes.topology.triangles)  # same fan split as the template's
    assert topo.udim_tiles == [1001, 1002]
    assert loaded.metadata["name"] == "house" and loaded.metadata["template"] == "house00.obj"
    assert loaded.metadata["num_shapes"] == NUM_SHAPES
    prior = LinearPrior.from_file(output)
    assert reconstruction_error(loaded, shapes.vertices.float())["max_mm"] < 1e-2
    assert prior.version and len(prior.version) == 16


def test_folder_groups_become_vertex_groups(tmp_path, shapes):
    folder = write_shape_folder(tmp_path / "grouped", shapes)
    template = folder / "house00.obj"
    lines = template.read_text().splitlines()
    first_face = next(i for i, line in enumerate(lines) if line.startswith("f "))
    lines.insert(first_face, "g floor")
    lines.insert(first_face + 2, "g walls_and_roof")
    template.write_text("\n".join(lines) + "\n")
    loaded = shapes_from_obj_folder(folder)
    assert loaded.topology.vertex_groups["floor"].tolist() == [0, 1, 2, 3]
    assert loaded.topology.vertex_groups["walls_and_roof"].tolist() == list(range(9))


def test_mismatched_vertex_count_names_file_and_counts(shape_folder, tmp_path):
    bad = shape_folder / "house07.obj"
    bad.write_text(bad.read_text().replace("vt ", "v 0 0 0\nvt ", 1))
    output = tmp_path / "never.safetensors"
    with pytest.raises(TopologyMismatchError, match="house07.obj has 10 vertices but the template house00.obj has 9"):
        build_prior(str(shape_folder), output, num_components=2)
    assert not output.exists() and not list(tmp_path.glob(".tmp-*"))


def test_mismatched_face_count_names_file_and_counts(shape_folder):
    bad = shape_folder / "house03.obj"
    bad.write_text(bad.read_text() + "f 1/1 2/2 3/3\n")
    with pytest.raises(TopologyMismatchError, match="house03.obj has 10 faces but the template house00.obj has 9"):
        shapes_from_obj_folder(shape_folder)


def test_non_finite_obj_is_named(shape_folder):
    bad = shape_folder / "house05.obj"
    bad.write_text(bad.read_text().replace("v ", "v inf ", 1).replace("v inf ", "v inf 0 0 #", 1))
    with pytest.raises(InvalidMeshError, match="house05.obj has non-finite"):
        shapes_from_obj_folder(shape_folder)


def test_empty_folder(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.txt").write_text("no meshes here")
    with pytest.raises(InvalidMeshError, match="no .obj files in"):
        build_prior(str(tmp_path / "empty"), tmp_path / "p.safetensors")


def test_missing_source_and_bad_output_suffix(tmp_path, shape_folder):
    with pytest.raises(ConfigError, match="is not a folder"):
        build_prior(str(tmp_path / "nowhere"), tmp_path / "p.safetensors")
    with pytest.raises(ConfigError, match="end in .safetensors"):
        build_prior(str(shape_folder), tmp_path / "p.npz")


def test_template_without_uvs(tmp_path):
    folder = tmp_path / "nouv"
    folder.mkdir()
    for name in ("a.obj", "b.obj"):
        (folder / name).write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(InvalidMeshError, match="a.obj has no UVs"):
        shapes_from_obj_folder(folder)


def test_sampler_source_needs_a_sampler(tmp_path):
    from morph.testing.tiny_prior import registered_tiny_prior

    with registered_tiny_prior():
        with pytest.raises(PluginError, match="geometry plugin 'tiny' has no sampler"):
            build_prior("sampler:tiny", tmp_path / "p.safetensors")


def test_seed_options_only_for_samplers(shape_folder, tmp_path):
    with pytest.raises(ConfigError, match="apply to sampler sources only"):
        build_prior(str(shape_folder), tmp_path / "p.safetensors", num_shapes=3)


def test_outputs_are_written_atomically(shape_folder, tmp_path):
    output = tmp_path / "house.safetensors"
    build_prior(str(shape_folder), output, num_components=2)
    before = output.read_bytes()
    with pytest.raises(ConfigError):
        build_prior(str(shape_folder), output, num_components=99, overwrite=True)
    assert output.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["house.safetensors", "shapes"]
