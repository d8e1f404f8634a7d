"""`morph score` offline: the random-weight CLIP of `morph dev tiny-models`, marked as such wherever
it shows, scores a mesh; a damaged USD file is one line naming the file and the fix."""

from __future__ import annotations

import json

import pytest
import trimesh

from morph_cli.testing import folder_hash, morph, one_line

pytestmark = pytest.mark.slow  # writes the tiny models and exports a tiny CLIP (~30 s on 2 cores)


@pytest.fixture(scope="module")
def tiny_folder(tmp_path_factory):
    from morph_diffusion.tiny import write_tiny_models

    return write_tiny_models(tmp_path_factory.mktemp("tiny") / "tiny", extras=True)


def test_tiny_models_write_a_clip_marked_as_random(tiny_folder):
    clip = tiny_folder.root / "clip-random-weights"
    manifest = json.loads((clip / "clip.json").read_text())
    assert manifest["random_weights"] is True and manifest["source"].startswith("random weights, seed 0")
    assert (clip / "README.txt").read_text().startswith("RANDOM WEIGHTS: ")
    assert [extra["path"] for extra in tiny_folder.extras] == ["clip-random-weights"]
    assert json.loads((tiny_folder.root / "extras.json").read_text()) == list(tiny_folder.extras)


def test_the_tiny_clip_scores_a_mesh_offline_and_says_it_is_random(monkeypatch, capsys, tmp_path, tiny_folder):
    mesh = tmp_path / "box.glb"
    trimesh.creation.box(extents=(0.6, 0.4, 1.0)).export(mesh)
    clip = tiny_folder.root / "clip-random-weights"
    assert morph(monkeypatch, "score", mesh, "-p", "a box", "--model", clip, "--json", tmp_path / "s.json") == 0
    err = one_line(capsys.readouterr().err)
    assert (f"note: {clip} is a CLIP with random weights (morph dev tiny-models): its scores mean nothing; "
            f"export a real one with `morph metric export-clip`") in err
    (row,) = json.loads((tmp_path / "s.json").read_text())["results"]
    assert row["path"] == str(mesh) and isinstance(row["color"], float)


@pytest.mark.parametrize("name, content, reason", [
    ("scene.usdc", bytes(range(256)) * 16, "Sdf crate bootstrap section corrupt"),
    ("scene.usda", b"hello\n", "<{path}> is not a valid usda layer"),
])
def test_a_garbage_usd_file_is_one_line(monkeypatch, capsys, tmp_path, tiny_folder, name, content, reason):
    """The reason is USD's own message about the file, not its C++ call sites nor "Failed to open layer"."""
    path = tmp_path / name
    path.write_bytes(content)
    before = folder_hash(tmp_path)
    clip = tiny_folder.root / "clip-random-weights"
    assert morph(monkeypatch, "score", path, "-p", "a box", "--model", clip) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert one_line(err[err.index("error:"):]) == (
        f"error: cannot read {path} as USD ({reason.format(path=path)}): the file is damaged or not USD "
        f"({len(content)} bytes); export it again, or score an OBJ/GLB export of it")
    assert folder_hash(tmp_path) == before


def test_tiny_models_overwrite_keeps_working_with_the_nested_clip_folder(monkeypatch, tmp_path):
    """The CLIP folder has its own marker inside the tiny-models folder: --overwrite must still accept it."""
    from morph_diffusion.tiny import write_tiny_models

    folder = write_tiny_models(tmp_path / "tiny", extras=True).root
    write_tiny_models(folder, overwrite=True, extras=True)
    assert (folder / "clip-random-weights" / "clip.json").is_file()
