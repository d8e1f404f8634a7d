"""ictface exports its expressions under ARKit's 52 names: the table, the sums, left/right, the switch."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from morph.rigs.arkit import ARKIT_BLENDSHAPES, ICT_FACEKIT, ICT_ONLY, ICT_ORDER, arkit_coverage
from morph.errors import ConfigError
from morph_ictface import ICTFacePrior, world_to_ict
from morph_ictface.testing import obj_vertices, reduced_folder

EXPECTED_ARKIT_ORDER = [name for name in ARKIT_BLENDSHAPES if name != "tongueOut"] + list(ICT_ONLY)


def test_every_arkit_name_appears_once_mapped_or_missing():
    assert len(ARKIT_BLENDSHAPES) == 52 and len(set(ARKIT_BLENDSHAPES)) == 52
    assert list(ICT_FACEKIT) == list(ARKIT_BLENDSHAPES)
    assert [name for name, sources in ICT_FACEKIT.items() if not sources] == ["tongueOut"]
    sources = [source for ict in ICT_FACEKIT.values() for source in ict]
    assert len(sources) == len(set(sources)) == 53  # every listed ICT shape feeds exactly one ARKit shape
    assert sorted(sources + list(ICT_ONLY)) == sorted(ICT_ORDER)
    assert {name: ict for name, ict in ICT_FACEKIT.items() if len(ict) > 1} == {
        "browInnerUp": ("browInnerUp_L", "browInnerUp_R"), "cheekPuff": ("cheekPuff_L", "cheekPuff_R")}


@pytest.mark.parametrize("arkit", [name for name, ict in ICT_FACEKIT.items() if len(ict) == 1])
def test_one_to_one_entries_are_the_suffix_rule(arkit):
    # ARKit's ...Left/...Right is ICT's ..._L/..._R; a name without a side is the same in both
    expected = arkit[:-4] + "_L" if arkit.endswith("Left") else arkit[:-5] + "_R" if arkit.endswith("Right") else arkit
    if arkit in ("jawLeft", "jawRight", "mouthLeft", "mouthRight"):  # a direction of motion, not a side
        expected = arkit
    assert ICT_FACEKIT[arkit] == (expected,)


def test_the_table_knows_every_shape_the_published_folder_has(facekit_dir):
    listed = json.loads((facekit_dir / "vertex_indices.json").read_text())["expressions"]
    assert list(ICT_ORDER) == listed + list(ICT_ONLY)
    shapes = {path.stem for path in facekit_dir.glob("*.obj")
              if path.stem != "generic_neutral_mesh" and not path.stem.startswith("identity")}
    assert shapes == set(ICT_ORDER)  # no other shape files in FaceXModel


@pytest.mark.slow  # the real ICT model (converted on the session's first use)
def test_default_names_are_arkit_then_the_ict_only_shapes(default_prior, facekit_dir):
    topology = default_prior.topology
    assert list(topology.expression_names) == EXPECTED_ARKIT_ORDER and len(EXPECTED_ARKIT_ORDER) == 55
    assert topology.expression_deltas.shape == (55, 23823, 3)
    assert "tongueOut" not in topology.expression_names


@pytest.mark.slow  # the real ICT model (converted on the session's first use)
@pytest.mark.parametrize("arkit", ["eyeBlinkLeft", "jawOpen", "mouthSmileRight", "browInnerUp", "cheekPuff"])
def test_an_arkit_target_is_the_sum_of_its_ict_files(full_arkit_prior, facekit_dir, arkit):
    topology = full_arkit_prior.topology
    delta = topology.expression_deltas[topology.expression_names.index(arkit)].double().numpy()
    neutral = obj_vertices(facekit_dir / "generic_neutral_mesh.obj")
    expected = sum(obj_vertices(facekit_dir / f"{source}.obj") - neutral for source in ICT_FACEKIT[arkit])
    # through the frame: world deltas are 0.01 * R * ICT deltas, so world_to_ict undoes them
    assert np.abs(world_to_ict(delta) - expected).max() < 1e-4  # centimetres
    if len(ICT_FACEKIT[arkit]) > 1:  # both halves move: the sum differs from either half
        halves = [np.abs(obj_vertices(facekit_dir / f"{s}.obj") - neutral).max(axis=1) > 1e-3
                  for s in ICT_FACEKIT[arkit]]
        assert halves[0].sum() > 100 and halves[1].sum() > 100


def _weighted_mean_x(topology, mean: torch.Tensor, name: str) -> tuple[float, float]:
    """(displacement-weighted x of the moved vertices, displacement-weighted dx), metres."""
    delta = topology.expression_deltas[topology.expression_names.index(name)].double()
    weight = delta.norm(dim=1)
    weight = weight / weight.sum()
    return float((weight * mean[:, 0].double()).sum()), float((weight * delta[:, 0]).sum())


@pytest.mark.slow  # the real ICT model (converted on the session's first use)
def test_left_is_the_subjects_left_plus_x(default_prior):
    # the face looks toward -y, z up: the subject's left is +x (forward x up = (0,-1,0) x (0,0,1) = -x is right)
    topology, mean = default_prior.topology, default_prior.model.mean
    sided = [(name, name[:-4] + "Right") for name in topology.expression_names if name.endswith("Left")
             and name not in ("jawLeft", "mouthLeft")]
    sided += [(name, name[:-2] + "_R") for name in topology.expression_names if name.endswith("_L")]
    assert len(sided) == 18 + 2  # 18 sided ARKit pairs, cheekRaiser and PupilDilate
    for left, right in sided:
        x_left, _ = _weighted_mean_x(topology, mean, left)
        x_right, _ = _weighted_mean_x(topology, mean, right)
        assert x_left > 0.01 and x_right < -0.01, (left, x_left, x_right)  # centimetres off the midline
    for name, sign in (("jawLeft", 1), ("mouthLeft", 1), ("jawRight", -1), ("mouthRight", -1)):
        x, dx = _weighted_mean_x(topology, mean, name)
        assert abs(x) < 0.005 and sign * dx > 0.004, (name, x, dx)  # the midline moves toward that side
    x_blink, _ = _weighted_mean_x(topology, mean, "eyeBlinkLeft")
    assert abs(x_blink - 0.0327) < 0.002  # measured: 3.27 cm to the subject's left


@pytest.mark.slow  # the real ICT model (converted on the session's first use)
def test_ict_switch_keeps_the_files_names_and_changes_the_version(facekit_dir, session_cache_dir, monkeypatch,
                                                                 default_prior):
    monkeypatch.setenv("MORPH_CACHE_DIR", str(session_cache_dir))
    ict = ICTFacePrior(ICTFacePrior.Config(path=str(facekit_dir), expression_names="ict"))
    assert list(ict.topology.expression_names) == list(ICT_ORDER)
    assert ict.version != default_prior.version
    assert torch.equal(ict.topology.triangles, default_prior.topology.triangles)
    e_ict, e_arkit = ict.topology.expression_names.index("eyeBlink_L"), default_prior.topology.expression_names.index("eyeBlinkLeft")
    assert torch.equal(ict.topology.expression_deltas[e_ict], default_prior.topology.expression_deltas[e_arkit])
    assert ict.model.metadata["expression_names_mode"].startswith("ict (")
    assert ict.model.metadata["arkit_missing"] == ["tongueOut"]  # a capture still drives 51 shapes


def test_an_unknown_naming_is_a_config_error(facekit_dir):
    with pytest.raises(ConfigError) as info:
        ICTFacePrior(ICTFacePrior.Config(path=str(facekit_dir), expression_names="ARKit"))
    assert str(info.value) == ("geometry.expression_names='ARKit'; choose arkit (ARKit's 52 names, what "
                               "face-capture apps send) or ict (ICT FaceKit's own names)")


@pytest.mark.slow  # the real ICT model (converted on the session's first use)
def test_a_reduced_model_maps_what_it_has(facekit_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("MORPH_CACHE_DIR", str(tmp_path / "cache"))
    folder = reduced_folder(facekit_dir, tmp_path / "FaceXModel")  # jawOpen, eyeBlink_L
    (folder / "browInnerUp_L.obj").symlink_to(facekit_dir / "browInnerUp_L.obj")  # half of a split pair
    indices = json.loads((folder / "vertex_indices.json").read_text())
    indices["expressions"].append("browInnerUp_L")
    (folder / "vertex_indices.json").write_text(json.dumps(indices))
    prior = ICTFacePrior(ICTFacePrior.Config(path=str(folder), num_identities=2, submeshes=["face", "head_neck"]))
    # a lone half is no ARKit shape: it keeps its ICT name after the ARKit ones
    assert prior.topology.expression_names == ("eyeBlinkLeft", "jawOpen", "browInnerUp_L")
    assert prior.model.metadata["arkit_shapes"] == "2 of 52 mapped"
    assert len(prior.model.metadata["arkit_missing"]) == 50
    assert arkit_coverage(prior.topology.expression_names)[0] == ["eyeBlinkLeft", "jawOpen"]
