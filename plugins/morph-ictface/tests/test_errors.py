"""Bad input: each a clear MorphError naming the file and how to get the model; no cache written."""

from __future__ import annotations

import pytest

from morph.errors import ConfigError, PriorFileError, TopologyMismatchError
from morph_ictface import ICTFacePrior
from morph_ictface.testing import linked_copy, reduced_folder


def _load(folder, **config):
    return ICTFacePrior(ICTFacePrior.Config(path=str(folder), **config))


def _assert_download_hint(message: str) -> None:
    assert "https://github.com/ICT-VGL/ICT-FaceKit" in message
    assert "morph prior fetch ictface" in message and "MIT" in message


def test_missing_folder(tmp_path):
    with pytest.raises(PriorFileError) as info:
        _load(tmp_path / "nowhere")
    assert str(tmp_path / "nowhere") in str(info.value) and "geometry.path" in str(info.value)
    _assert_download_hint(str(info.value))


def test_nothing_configured_names_every_place_tried(tmp_path, monkeypatch):
    monkeypatch.delenv("MORPH_ICT_FACEKIT", raising=False)
    monkeypatch.setenv("MORPH_CACHE_DIR", str(tmp_path / "cache"))
    with pytest.raises(PriorFileError) as info:
        ICTFacePrior()
    message = str(info.value)
    assert "MORPH_ICT_FACEKIT" in message and str(tmp_path / "cache" / "ict-facekit") in message
    _assert_download_hint(message)


def test_environment_variable_is_honoured(facekit_dir, tmp_path, monkeypatch):
    folder = reduced_folder(facekit_dir, tmp_path / "FaceXModel")
    monkeypatch.setenv("MORPH_ICT_FACEKIT", str(tmp_path))  # a folder holding FaceXModel/ is fine
    prior = ICTFacePrior(ICTFacePrior.Config(num_identities=2))
    assert prior.model.metadata["source_path"] == str(folder.resolve())


def test_missing_vertex_indices(facekit_dir, tmp_path):
    folder = linked_copy(facekit_dir, tmp_path / "FaceXModel", skip={"vertex_indices.json"})
    with pytest.raises(PriorFileError) as info:
        _load(folder)
    assert str(folder / "vertex_indices.json") in str(info.value)
    _assert_download_hint(str(info.value))


def test_missing_neutral(facekit_dir, tmp_path):
    folder = linked_copy(facekit_dir, tmp_path / "FaceXModel", skip={"generic_neutral_mesh.obj"})
    with pytest.raises(PriorFileError, match="missing generic_neutral_mesh.obj"):
        _load(folder)


def test_missing_identity_is_strict_by_default(facekit_dir, tmp_path):
    folder = linked_copy(facekit_dir, tmp_path / "FaceXModel", skip={"identity042.obj"})
    with pytest.raises(PriorFileError) as info:
        _load(folder)
    message = str(info.value)
    assert "identity042.obj" in message and "num_identities=100" in message
    _assert_download_hint(message)


def test_missing_expression(facekit_dir, tmp_path):
    folder = linked_copy(facekit_dir, tmp_path / "FaceXModel", skip={"mouthPucker.obj"})
    with pytest.raises(PriorFileError, match="mouthPucker.obj"):
        _load(folder, num_identities=2)


def _rewrite(folder, name, transform):
    path = folder / name
    text = path.resolve().read_text()
    path.unlink()
    path.write_text(transform(text))


def test_identity_with_other_vertex_count(facekit_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("MORPH_CACHE_DIR", str(tmp_path / "cache"))
    folder = linked_copy(facekit_dir, tmp_path / "FaceXModel")
    _rewrite(folder, "identity000.obj", lambda text: text.replace("\nv ", "\n# v ", 1))
    with pytest.raises(TopologyMismatchError) as info:
        _load(folder, num_identities=2)
    message = str(info.value)
    assert str(folder / "identity000.obj") in message and "26718 vertices" in message
    assert "26719" in message
    _assert_download_hint(message)
    assert list((tmp_path / "cache" / "priors").iterdir()) == []  # nothing half-written


def test_expression_with_other_faces(facekit_dir, tmp_path):
    folder = reduced_folder(facekit_dir, tmp_path / "FaceXModel")
    _rewrite(folder, "jawOpen.obj", lambda text: text.replace("\nf 874/1 12/2 871/3 873/4",
                                                              "\nf 874/1 12/2 873/4 871/3"))
    with pytest.raises(TopologyMismatchError, match="jawOpen.obj: its faces differ"):
        _load(folder, num_identities=2)


def test_reformatted_but_equal_faces_are_accepted(facekit_dir, tmp_path):
    folder = reduced_folder(facekit_dir, tmp_path / "FaceXModel")
    _rewrite(folder, "identity001.obj", lambda text: text.replace("usemtl", "# usemtl"))
    assert _load(folder, num_identities=2).num_coefficients == 2


def test_neutral_with_other_vertex_count(facekit_dir, tmp_path):
    folder = reduced_folder(facekit_dir, tmp_path / "FaceXModel")
    _rewrite(folder, "generic_neutral_mesh.obj", lambda text: text + "v 0 0 0\n")
    with pytest.raises(TopologyMismatchError, match="26720 vertices and 26384 polygons"):
        _load(folder, num_identities=2)


def test_bad_submesh_names(facekit_dir, tmp_path):
    with pytest.raises(ConfigError, match="unknown ICT submesh.*'nose'.*head_neck"):
        _load(facekit_dir, submeshes=["face", "nose"])
    folder = reduced_folder(facekit_dir, tmp_path / "FaceXModel")
    with pytest.raises(ConfigError, match=r"use vertices of \['face'\]; add those"):
        _load(folder, num_identities=2, submeshes=["mouth_socket"])
