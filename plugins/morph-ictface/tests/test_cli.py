"""The CLI agrees with the plugin: ``morph prior info ictface --json`` and ``morph prior fetch ictface``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tarfile

import pytest

from morph_ictface.testing import reduced_folder


def _morph(*args: str, env: dict) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "morph_cli", *args], capture_output=True, text=True,
                          env={**os.environ, **env}, timeout=300)


@pytest.mark.slow
def test_prior_info_json_agrees_with_the_plugin(default_prior, facekit_dir, session_cache_dir):
    result = _morph("prior", "info", "ictface", "--json",
                    env={"MORPH_ICT_FACEKIT": str(facekit_dir), "MORPH_CACHE_DIR": str(session_cache_dir)})
    assert result.returncode == 0, result.stdout + result.stderr
    info = json.loads(result.stdout)
    topology = default_prior.topology
    assert (info["vertices"], info["quads"], info["polygon_triangles"]) == (23823, 23336, 548)
    assert info["triangles"] == topology.num_triangles and info["udim_tiles"] == [1001, 1002, 1003, 1004]
    assert info["num_coefficients"] == 100 and info["expressions"] == 55  # 51 ARKit + 4 ICT-only
    assert info["expression_names_mode"].startswith("arkit (") and info["arkit_missing"] == ["tongueOut"]
    assert info["arkit_shapes"] == "51 of 52 mapped (2 summed from ICT halves)"
    assert info["arkit_summed"] == ["browInnerUp = browInnerUp_L + browInnerUp_R",
                                    "cheekPuff = cheekPuff_L + cheekPuff_R"]
    assert info["ict_only_expressions"] == ["cheekRaiser_L", "cheekRaiser_R", "PupilDilate_L", "PupilDilate_R"]
    assert set(info["bounds"]["lower"]) == {-6.0} and set(info["bounds"]["upper"]) == {6.0}
    assert info["plugin"] == "ictface" and info["version"] == default_prior.version
    assert info["prompt_template"] == "portrait of {prompt}, shaved head"
    assert "nose_tip" in info["vertex_groups"]


def test_prior_info_without_a_model_says_where_to_get_it(tmp_path):
    env = {"MORPH_ICT_FACEKIT": "", "MORPH_CACHE_DIR": str(tmp_path)}
    result = _morph("prior", "info", "ictface", "--json", env=env)
    assert result.returncode != 0
    assert "morph prior fetch ictface" in result.stdout + result.stderr
    assert "Traceback" not in result.stdout + result.stderr


def test_prior_fetch_command_unpacks_a_local_archive(facekit_dir, tmp_path):
    folder = reduced_folder(facekit_dir, tmp_path / "src" / "FaceXModel", num_identities=1)
    archive = tmp_path / "small.tar"
    with tarfile.open(archive, "w", dereference=True) as package:
        package.add(folder, arcname="ICT-FaceKit-main/FaceXModel")
    result = _morph("prior", "fetch", "ictface", "--url", archive.as_uri(), "--dest", str(tmp_path / "out"),
                    env={"MORPH_CACHE_DIR": str(tmp_path / "cache")})
    assert result.returncode == 0, result.stdout + result.stderr
    assert (tmp_path / "out" / "FaceXModel" / "identity000.obj").is_file()
    assert "FaceXModel" in result.stdout


@pytest.mark.parametrize("archive", ["missing.tar", "garbage.tar"])
def test_a_failed_fetch_leaves_no_empty_folders(monkeypatch, capsys, tmp_path, archive):
    from morph_cli.testing import morph, one_line

    (tmp_path / "garbage.tar").write_bytes(b"not an archive at all")
    dest = tmp_path / "new" / "deeper"
    assert morph(monkeypatch, "prior", "fetch", "ictface", "--url", (tmp_path / archive).as_uri(),
                 "--dest", dest) == 1
    err = one_line(capsys.readouterr().err)
    assert "Traceback" not in err and ("check the URL" in err or "point --url at" in err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["garbage.tar"]
