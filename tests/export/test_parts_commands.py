"""The commands that read a run back keep working when its mesh is made of parts: ``morph animate``
(every part moves, in the GLB and the USD as morph's own skinning poses it), ``morph edit`` (every
part takes the new shape) and scoring's mesh reader (every part's vertices)."""

from __future__ import annotations

import numpy as np
import pygltflib as gl
import pytest

from morph.animation.animate import animate_run, load_clip
from morph.animation.asset import asset_target, posed_vertices, rest_vertices
from morph.export import read_usd_meshes, validate_usd, write_glb
from morph.export.usd_check import usd_posed_points
from morph.io.gltf import read_glb
from morph.io.mesh_file import load_mesh_file
from morph.run.editing import edit_run
from morph.run.folder import load_run
from morph.testing.parts import HOUSE_VERTICES, TinyPartsPrior
from morph.testing.tiny_prior import TinyPrior, registered_tiny_prior, write_tiny_run
from morph.testing.validators import assert_valid_gltf
from tests.animation.clips import swing_clip


@pytest.fixture(scope="module")
def parts_run(tmp_path_factory):
    with registered_tiny_prior(TinyPartsPrior):
        yield write_tiny_run(tmp_path_factory.mktemp("parts") / "run", prior=TinyPartsPrior()), TinyPartsPrior()


def test_animate_moves_every_part_as_morphs_skinning_does(parts_run, tmp_path):
    run, prior = parts_run
    record = load_run(run)
    target = asset_target(prior, record.coefficients)
    clip = swing_clip(target, frames=6, fps=24.0, travel=0.2, expressions={"roofUp": (0.0, 1.0)})
    house = TinyPrior()  # the motion comes from a one-part asset on the same skeleton
    write_glb(tmp_path / "motion.glb", rest_vertices(house, record.coefficients), house.topology, None,
              target.rest_heads, animation=clip)
    folder = tmp_path / "played"
    animate_run(run, tmp_path / "motion.glb", folder, size=16)
    assert_valid_gltf(folder / "mesh.glb")
    gltf = gl.GLTF2.load_binary(str(folder / "mesh.glb"))
    assert [m.name for m in gltf.meshes] == ["body", "shell"]
    weights = [gltf.nodes[c.target.node].name for c in gltf.animations[0].channels if c.target.path == "weights"]
    assert weights == ["body", "shell"]
    assert validate_usd(folder / "mesh.usdc") == []
    written = load_clip(folder / "clip.npz")  # the clip as the animation folder holds it, on the rig's rest
    expected = posed_vertices(rest_vertices(prior, record.coefficients), prior.topology, written, target)
    parts = {"body": slice(0, HOUSE_VERTICES), "shell": slice(HOUSE_VERTICES, None)}
    for name, rows in parts.items():
        first, last = (usd_posed_points(folder / "mesh.usdc", t, mesh=name) for t in (0, 5))
        assert np.abs(last - first).max() > 0.05  # the part travels and swings
        np.testing.assert_allclose(last, expected[5][rows], atol=2e-4)


def test_edit_reshapes_every_part_and_scoring_reads_every_parts_vertices(parts_run, tmp_path):
    run, prior = parts_run
    folder = edit_run(run, {"pc1": 2.5}, tmp_path / "taller").folder  # the fixture keeps tiny_parts registered
    record = load_run(folder)
    verts = prior.vertices(record.coefficients[None])[0].numpy()
    meshes = read_usd_meshes(folder / "mesh.usdc")
    np.testing.assert_allclose(meshes["shell"].points, verts[HOUSE_VERTICES:], atol=1e-6)
    glb = read_glb(folder / "mesh.glb")
    assert glb.mesh_names == ["body", "shell"]
    for suffix in ("glb", "usdc", "obj"):
        loaded = load_mesh_file(folder / f"mesh.{suffix}").verts_world.numpy()
        distance = np.linalg.norm(verts[:, None] - loaded[None], axis=2).min(axis=1)
        assert distance.max() < 1e-4, suffix  # every vertex of both parts is in the file


def test_a_multi_part_animation_is_itself_a_motion_source(parts_run, tmp_path):
    """The weights of every part's node name the same targets: reading them back gives the clip once."""
    run, prior = parts_run
    record = load_run(run)
    target = asset_target(prior, record.coefficients)
    clip = swing_clip(target, frames=5, fps=24.0, travel=0.1, expressions={"roofUp": (0.0, 1.0)})
    write_glb(tmp_path / "dressed_motion.glb", rest_vertices(prior, record.coefficients), prior.topology, None,
              target.rest_heads, animation=clip)
    animate_run(run, tmp_path / "dressed_motion.glb", tmp_path / "again", size=16)
    again = load_clip(tmp_path / "again" / "clip.npz")
    assert again.num_frames == 5 and "roofUp" in again.expression_names
    roof = again.expression_weights[:, list(again.expression_names).index("roofUp")]
    np.testing.assert_allclose(roof, np.linspace(0.0, 1.0, 5), atol=1e-6)
