"""Motion files that are almost right: each message names the file (and line) and what is wrong
with it, never a neighbouring cause ("sparse or interleaved", "unknown format … reads .json")."""

from __future__ import annotations

import warnings

import numpy as np
import pygltflib as gl
import pytest

from morph.animation import animation_target
from morph.animation.bvh import read_bvh, read_bvh_source
from morph.animation.gltf_motion import read_gltf_motion
from morph.rigs.humanoid import humanoid_map_problems
from morph.io.motion import read_motion_file
from morph.errors import ExportError, InputFileError
from morph.testing.tiny_prior import TinyPrior

from .skeletons import skeleton
from .test_animate import plugins  # noqa: F401 - the fixture registering the tiny prior
from .test_gltf_motion import _animated_glb, _clip

HIPS_AND_SPINE = """HIERARCHY
ROOT Hips
{
  OFFSET 0 100 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 50 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
0 100 0 0 0 0 0 0 0
0 100 0 10 0 0 5 0 0
"""


def test_a_bvh_with_a_byte_order_mark_reads_as_without(tmp_path):
    plain, marked = tmp_path / "plain.bvh", tmp_path / "marked.bvh"
    plain.write_text(HIPS_AND_SPINE)
    marked.write_bytes(b"\xef\xbb\xbf" + HIPS_AND_SPINE.encode())
    a, b = read_bvh_source(plain), read_bvh_source(marked)
    assert a.joint_names == b.joint_names == ("Hips", "Spine")
    np.testing.assert_allclose(a.rotations, b.rotations)


@pytest.mark.parametrize("text, message", [
    (HIPS_AND_SPINE.replace("JOINT Spine", "JOINT Hips"),
     "{path}:6: joint name 'Hips' is used twice (first on line 2); rename one of them, every joint of a BVH file "
     "needs its own name"),
    (HIPS_AND_SPINE.replace("0 100 0 10 0 0 5 0 0", "0 100 0 10 nan 0 5 0 0"),
     "{path}:20: 'nan' in the MOTION block is not a finite number; fix the frame line (an exporter writes nan "
     "for a channel it could not solve)"),
])
def test_bvh_files_that_would_change_the_motion_silently_are_refused(tmp_path, text, message):
    path = tmp_path / "clip.bvh"
    path.write_text(text)
    with pytest.raises(InputFileError) as raised:
        read_bvh_source(path)
    assert str(raised.value) == message.format(path=path)


def test_a_partial_skeleton_in_a_known_naming_is_told_what_it_lacks(tmp_path):
    path = tmp_path / "hips.bvh"
    path.write_text(HIPS_AND_SPINE)
    with pytest.raises(InputFileError) as raised:
        read_bvh(path, skeleton("game_engine"))
    assert str(raised.value) == (
        f"{path}: no joint of hips.bvh (BVH) matches the target rig game_engine by name or humanoid bone: its "
        f"joints Hips (hips), Spine (spine) are mixamo_plain's names, but a naming is recognised only with all 15 "
        f"required humanoid bones, and it lacks head, leftUpperArm, leftLowerArm, leftHand …; rename the BVH "
        f"joints to the rig's names or a known naming (CMU, Mixamo, Unreal, MakeHuman)")


def test_unitys_capitalised_bone_names_are_given_their_vrm_spelling():
    sk = skeleton("cmu_mb")
    problems = humanoid_map_problems({"Hips": "Hips", "hipz": "LowerBack"}, sk.joint_names, sk.joint_parents)
    assert problems[:2] == [
        "humanoid bone 'Hips' is spelled 'hips' in VRM 1.0 (bone names start with a small letter: 'hips', "
        "'leftUpperLeg'); rename it to 'hips'",
        "unknown humanoid bone 'hipz' (known: VRM 1.0 names such as 'hips', 'leftUpperLeg')"]
    from morph.export.vrm import _check_humanoid

    with pytest.raises(ExportError, match=r"^humanoid bone 'LeftUpperLeg' is spelled 'leftUpperLeg' in VRM 1\.0"):
        _check_humanoid({"LeftUpperLeg": "LeftUpLeg"}, None)


@pytest.mark.parametrize("content, kind", [("[1, 2]", "a list"), ('"walk"', "a string"), ("3", "a number")])
def test_a_json_motion_file_of_the_wrong_shape_says_so(tmp_path, content, kind):
    path = tmp_path / "walk.json"
    path.write_text(content)
    with pytest.raises(InputFileError) as raised:
        read_motion_file(path)
    assert str(raised.value) == (
        f"{path}: this JSON file holds {kind} at its top level, but a motion .json is one object: an MPFB2 walk "
        f"cycle ({{\"animation_data\": …}}) or an anny FK pose ({{\"bone name\": rotation, …}}); give such a file, "
        f"or a .bvh, .glb/.gltf or Live Link Face .csv")


@pytest.fixture
def gltf_files(tmp_path):
    prior = TinyPrior()
    target = animation_target(prior, 0.5 * prior.bounds[1])
    glb = _animated_glb(tmp_path / "anim.glb", prior, target, _clip(target), "LINEAR")
    gltf = gl.GLTF2().load(str(glb))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pygltflib's "orphaned" note about its own conversion
        gltf.convert_buffers(gl.BufferFormat.BINFILE)
    gltf.save(str(tmp_path / "anim.gltf"))
    return target, glb, tmp_path / "anim.gltf", tmp_path / "0.bin"


def test_a_gltf_with_its_bin_beside_it_reads_without_pygltflib_notes(gltf_files, recwarn):
    target, glb, gltf, _ = gltf_files
    assert read_gltf_motion(gltf, target).num_frames == read_gltf_motion(glb, target).num_frames
    assert not [w for w in recwarn if "pygltflib" in str(w.filename) or "orphaned" in str(w.message)]


@pytest.mark.parametrize("damage", ["cut glb", "missing bin", "cut bin"])
def test_a_cut_or_missing_buffer_is_named_not_blamed_on_sparse_data(gltf_files, damage, recwarn):
    target, glb, gltf, bin_file = gltf_files
    size = bin_file.stat().st_size
    if damage == "cut glb":
        data = glb.read_bytes()
        glb.write_bytes(data[:len(data) - 200])
        path, message = glb, (f"{glb}: the file is cut short: its binary chunk holds {{have}} of the {size} bytes it "
                              f"declares (a download or copy that stopped early?); copy or export the .glb again")
    elif damage == "missing bin":
        bin_file.unlink()
        path, message = gltf, (f"{gltf}: its buffer 0 is the file 0.bin, which is missing ({bin_file} does not "
                               f"exist); keep 0.bin next to the .gltf, or export a .glb (one file)")
    else:
        bin_file.write_bytes(bin_file.read_bytes()[:100])
        path, message = gltf, (f"{gltf}: its buffer file {bin_file} holds 100 of the {size} bytes the .gltf declares "
                               f"(cut short?); copy or export 0.bin again")
    with pytest.raises(InputFileError) as raised:
        read_gltf_motion(path, target)
    text = str(raised.value)
    assert "sparse" not in text and "interleaved" not in text
    if damage == "cut glb":
        have = int(text.split("holds ")[1].split(" of")[0])
        assert have < size
        message = message.format(have=have)
    assert text == message
    assert not [w for w in recwarn if "pygltflib" in str(w.filename)]


def test_an_animation_folder_given_as_run_names_the_run_it_was_made_from(tmp_path, plugins, monkeypatch, capsys):
    """Not the old round: "incomplete, finish it with --resume" -> "--overwrite" -> "not a run folder"."""
    from tests.cli.helpers import folder_hash, morph, one_line
    from morph.testing.tiny_prior import write_tiny_run

    from .test_animate import _motion_glb

    run = write_tiny_run(tmp_path / "run")
    _motion_glb(run, tmp_path / "walk.glb")
    assert morph(monkeypatch, "animate", run, tmp_path / "walk.glb", "-o", tmp_path / "walking") == 0
    capsys.readouterr()
    before = folder_hash(tmp_path / "walking")
    assert morph(monkeypatch, "animate", tmp_path / "walking", tmp_path / "walk.glb", "-o", tmp_path / "again") == 1
    err = one_line(capsys.readouterr().err)
    assert err == (f"error: {tmp_path / 'walking'} is an animation folder (written by `morph animate`), not a run "
                   f"folder; pass the run it was made from: {run.resolve()} (an animation folder is not resumed or "
                   f"overwritten by `morph run`)")
    assert morph(monkeypatch, "animate", run.resolve(), tmp_path / "walk.glb", "-o", tmp_path / "again") == 0
    assert folder_hash(tmp_path / "walking") == before


def test_a_file_given_for_a_folder_and_a_folder_for_a_file_are_said_as_such(tmp_path, plugins, monkeypatch,
                                                                              capsys):
    from tests.cli.helpers import morph, one_line
    from morph.testing.tiny_prior import write_tiny_run

    from .test_animate import _motion_glb

    run = write_tiny_run(tmp_path / "run")
    _motion_glb(run, tmp_path / "walk.glb")
    (tmp_path / "motions").mkdir()
    cases = [
        ((tmp_path / "walk.glb", tmp_path / "walk.glb"),
         f"error: run folder {tmp_path / 'walk.glb'} is a file, not a folder; pass the folder `morph run -o` wrote "
         f"(it holds run.json)"),
        ((run, tmp_path / "motions"),
         f"error: motion file {tmp_path / 'motions'} is a folder, not a file; give a .bvh, .glb/.gltf, Live Link "
         f"Face .csv or MPFB2 .json file"),
    ]
    for (folder, motion), expected in cases:
        assert morph(monkeypatch, "animate", folder, motion, "-o", tmp_path / "never") == 1
        assert one_line(capsys.readouterr().err) == expected
    assert not (tmp_path / "never").exists()
