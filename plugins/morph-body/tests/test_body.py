"""The body prior as a user sees it: counts, reconstruction, skeleton per shape, export, caching."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import torch

from morph.prior import box_activation, read_obj, reconstruction_error, z_init
from morph_body.prior import BodyPrior
from morph_body.testing import SMALL

pytestmark = pytest.mark.slow  # the session's first use samples 500 bodies through anny

HELD_OUT_MEAN_MM = 3.0  # measured 1.5 mm (500 shapes, K = 100, 50 held-out bodies)
HELD_OUT_MAX_MM = 30.0  # measured 15 mm
LEG_CHAIN = ("upperleg01.L", "upperleg02.L", "lowerleg01.L", "lowerleg02.L", "foot.L")


def test_counts(body_prior):
    topo = body_prior.topology
    assert (topo.num_vertices, topo.num_triangles, topo.num_quads, topo.num_polygon_triangles) == \
        (13718, 27420, 13710, 0)
    assert topo.uvs.shape == (21334, 2) and topo.udim_tiles == [1001]
    assert body_prior.num_coefficients == 100
    assert len(topo.joint_names) == 104 and topo.joint_names[0] == "root" and topo.joint_parents[0] == -1
    assert int((topo.skin_weights > 0).sum(dim=1).max()) == 9
    assert len(topo.expression_names) == 52 and "jawOpen" in topo.expression_names
    assert body_prior.prompt_template == "{prompt}, shaved head, wearing a tank top"
    assert body_prior.model.metadata["num_shapes"] == 500 and body_prior.model.metadata["seed"] == 0


def test_held_out_reconstruction_error_at_k100(body_prior, record_property):
    held_out = BodyPrior.sample_shapes(20, seed=1)  # seed 1: none of these is in the training set
    error = reconstruction_error(body_prior.model, held_out.vertices.float())
    record_property("held_out_reconstruction_mm", error)
    print(f"\nbody prior K=100, 20 held-out bodies: {error}")
    assert error["mean_mm"] < HELD_OUT_MEAN_MM and error["max_mm"] < HELD_OUT_MAX_MM


def test_z_init_is_the_mean_standing_on_the_ground(body_prior):
    lower, upper = body_prior.bounds
    vertices = body_prior.vertices(box_activation(z_init(lower, upper), lower, upper)[None])[0]
    assert torch.allclose(vertices, body_prior.model.mean, atol=1e-5)
    assert abs(float(vertices[:, 2].min())) < 5e-3  # feet on z = 0
    assert 1.5 < float(vertices[:, 2].max()) < 2.1  # an adult's height in metres


def test_every_coefficient_stays_in_its_box(body_prior):
    lower, upper = body_prior.bounds
    z = torch.randn(64, 100, generator=torch.Generator().manual_seed(0)) * torch.logspace(-1, 8, 64)[:, None]
    coeffs = box_activation(z, lower, upper)
    assert bool(((coeffs >= lower) & (coeffs <= upper)).all())


def test_nose_tip_and_body_part_groups(body_prior):
    groups, mean = body_prior.topology.vertex_groups, body_prior.model.mean
    nose = int(groups["nose_tip"][0])
    assert groups["nose_tip"].numel() == 1 and nose in set(groups["head"].tolist())
    assert abs(float(mean[nose, 0])) < 5e-3  # on the mid-plane
    assert float(mean[nose, 1] - mean[groups["head"], 1].min()) < 2e-3  # (within 2 mm of) the head's front-most point
    assert float(mean[groups["hand.L"], 0].mean()) > 0.3 > -0.3 > float(mean[groups["hand.R"], 0].mean())


def test_jaw_open_expression_lowers_the_chin(body_prior):
    topo = body_prior.topology
    delta = topo.expression_deltas[topo.expression_names.index("jawOpen")]
    moved = delta.norm(dim=1) > 1e-3
    assert moved.any() and float(delta[moved, 2].mean()) < 0
    assert set(torch.nonzero(moved).squeeze(1).tolist()) <= set(topo.vertex_groups["head"].tolist()) | \
        set(topo.vertex_groups["tongue"].tolist()) | set(topo.vertex_groups["mouth_cavity"].tolist())


def _leg_length(prior, joints: torch.Tensor) -> float:
    index = [prior.topology.joint_names.index(name) for name in LEG_CHAIN]
    return float(sum((joints[b] - joints[a]).norm() for a, b in zip(index, index[1:])))


def test_a_taller_body_has_longer_leg_bones(body_prior):
    lower, upper = body_prior.bounds
    candidates = torch.zeros(20, 100)
    for k in range(10):  # each of the first components driven to both ends of its box
        candidates[2 * k, k], candidates[2 * k + 1, k] = lower[k], upper[k]
    heights = body_prior.vertices(candidates)[..., 2].max(dim=1).values
    k = int((heights[1::2] - heights[0::2]).abs().argmax())
    shapes = candidates[2 * k:2 * k + 2]
    order = heights[2 * k:2 * k + 2].argsort()  # short, tall
    short, tall = shapes[order[0]], shapes[order[1]]
    joints = body_prior.joints(torch.stack([short, tall]))
    assert float(heights[2 * k:2 * k + 2].max() - heights[2 * k:2 * k + 2].min()) > 0.1
    assert _leg_length(body_prior, joints[1]) > 1.05 * _leg_length(body_prior, joints[0])


def test_joints_sit_inside_their_own_body(body_prior):
    coeffs = body_prior.bounds[1] * 0.8 * (torch.arange(100) % 2 == 0)
    vertices, joints = body_prior.vertices(coeffs[None])[0], body_prior.joints(coeffs[None])[0]
    foot, head = body_prior.topology.joint_names.index("foot.L"), body_prior.topology.joint_names.index("head")
    assert float(joints[foot, 2]) < 0.2 * float(vertices[:, 2].max()) < float(joints[head, 2])
    assert float(joints[head, 2]) < float(vertices[:, 2].max())


def test_exported_obj_has_exactly_the_prior_quads_and_uvs(body_prior, tmp_path):
    from morph.export.obj import write_obj

    lower, upper = body_prior.bounds
    vertices = body_prior.vertices((0.5 * upper)[None])[0]
    obj_path, _ = write_obj(tmp_path / "body.obj", vertices, body_prior.topology, up_axis="z")
    mesh = read_obj(obj_path)
    topo = body_prior.topology
    assert torch.equal(torch.from_numpy(mesh.polygon_sizes), topo.polygon_sizes)
    assert torch.equal(torch.from_numpy(mesh.polygon_vertices), topo.polygon_vertices)
    assert torch.equal(torch.from_numpy(mesh.polygon_uvs), topo.polygon_uvs)
    assert torch.allclose(torch.from_numpy(mesh.uvs).float(), topo.uvs, atol=1e-5)
    assert torch.allclose(torch.from_numpy(mesh.vertices).float(), vertices, atol=1e-5)


def _run(code: str, cache) -> subprocess.CompletedProcess:
    env = {**os.environ, "MORPH_CACHE_DIR": str(cache)}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)


def test_cached_load_is_quick_and_never_imports_anny(body_prior, body_cache_dir):
    code = ("import json, sys, time; start = time.perf_counter(); from morph_body.prior import BodyPrior; "
            "imported = time.perf_counter(); prior = BodyPrior(); print(json.dumps({'anny': 'anny' in sys.modules, "
            "'import_s': imported - start, 'load_s': time.perf_counter() - imported, 'version': prior.version}))")
    result = _run(code, body_cache_dir)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    print(f"\ncached body prior: import (torch, morph) {report['import_s']:.2f} s, load {report['load_s']:.3f} s")
    assert report["anny"] is False and report["version"] == body_prior.version


def test_info_json_reports_the_counts(body_prior, body_cache_dir):
    env = {**os.environ, "MORPH_CACHE_DIR": str(body_cache_dir)}
    result = subprocess.run([sys.executable, "-m", "morph_cli", "prior", "info", "body", "--json"],
                            capture_output=True, text=True, env=env, timeout=300)
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    assert (info["vertices"], info["triangles"], info["quads"], info["polygon_triangles"], info["uvs"]) == \
        (13718, 27420, 13710, 0, 21334)
    assert info["udim_tiles"] == [1001] and info["num_coefficients"] == 100
    assert len(info["bounds"]["lower"]) == len(info["bounds"]["upper"]) == 100
    assert (info["joints"], info["max_skin_influences"], info["expressions"]) == (104, 9, 52)
    assert info["variance_explained"] > 0.9999 and info["plugin"] == "body"
    assert "nose_tip" in info["vertex_groups"] and info["version"] == body_prior.version


def test_small_builds_are_reproducible(small_body_prior, body_cache_dir):
    assert small_body_prior.num_coefficients == SMALL["num_components"]
    assert small_body_prior.model.metadata["num_shapes"] == SMALL["num_shapes"]
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("MORPH_CACHE_DIR", str(body_cache_dir))
        rebuilt = BodyPrior(BodyPrior.Config(rebuild=True, **SMALL))
    assert torch.equal(rebuilt.model.basis, small_body_prior.model.basis)
    assert rebuilt.version == small_body_prior.version  # the same file, byte for byte


def test_sampler_prefix_and_seed(small_body_prior):
    from morph_body.sampler import sample_parameters

    labels = (["gender", "age", "muscle"], ["nose-trans-up", "l-ear-lobe-incr", "r-ear-lobe-incr"])
    first, again = sample_parameters(3, 0, *labels), sample_parameters(3, 0, *labels)
    other = sample_parameters(3, 1, *labels)
    assert all((a == b).all() for a, b in zip(first, again))
    assert not (first[0] == other[0]).all()
    phenotypes, local = first
    assert 2 / 3 <= phenotypes[1] <= 1  # adults only
    assert abs(local[1] - local[2]) < 0.5  # left/right ears share one draw (plus a little asymmetry)
    # A larger sample extends a smaller one. What is guaranteed bit for bit is the *parameters* of
    # shape i (numpy, seeded by (seed, i) alone); the vertices go through anny's batched float64
    # kernels, whose reduction order may depend on the batch shape (2 vs 3 rows), so across sample
    # sizes they agree to rounding only (this assertion was once torch.equal and failed by chance).
    few, many = BodyPrior.sample_shapes(2, seed=5), BodyPrior.sample_shapes(3, seed=5)
    torch.testing.assert_close(few.vertices, many.vertices[:2], rtol=0, atol=1e-9)  # metres: far below a nanometre
    assert (many.vertices[2] - many.vertices[1]).abs().max() > 1e-3  # and the third shape is a different body


def test_explicit_path(small_body_prior, tmp_path):
    from morph.prior import save_prior

    path = save_prior(tmp_path / "mine.safetensors", small_body_prior.model)
    prior = BodyPrior(BodyPrior.Config(path=str(path)))
    assert prior.num_coefficients == SMALL["num_components"] and prior.version == small_body_prior.version
