"""``morph animate``'s bounds, checked before any frame is read, posed or written: --fps, the frame budget
(--max-frames, a BVH file's header first), and a --frames range past the clip's end."""

from __future__ import annotations

import pytest

from morph.animation.asset import asset_target
from morph.animation.bvh import bvh_frames, write_bvh
from morph.run.folder import load_run
from morph.testing.tiny_prior import TinyPrior
from tests.cli.helpers import morph, one_line

from .clips import swing_clip
from .test_animate import _motion_glb, plugins, run  # noqa: F401  (fixtures)


def _bvh(run_folder, path, frames):
    record = load_run(run_folder)
    target = asset_target(TinyPrior(), record.coefficients)
    return write_bvh(path, swing_clip(target, frames=frames, fps=30.0), target)


def test_an_fps_above_motion_captures_is_refused_with_the_bound(run, tmp_path, monkeypatch, capsys):
    _motion_glb(run, tmp_path / "walk.glb")
    assert morph(monkeypatch, "animate", run, tmp_path / "walk.glb", "-o", tmp_path / "out", "--fps", "1e8") == 1
    err = one_line(capsys.readouterr().err)
    assert "--fps 1e+08 is above 1000" in err and "pass --fps 1000 or less" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_a_long_bvh_is_refused_from_its_header_with_the_numbers_and_the_fixes(run, tmp_path, monkeypatch, capsys):
    path = _bvh(run, tmp_path / "long.bvh", 300)
    assert bvh_frames(path)[0] == 300
    assert morph(monkeypatch, "animate", run, path, "-o", tmp_path / "out", "--max-frames", "100") == 1
    err = one_line(capsys.readouterr().err)
    assert "has 300 frames at 30 fps" in err and "more than --max-frames 100" in err
    assert "--frames A:B" in err and "--max-frames 300" in err
    assert not (tmp_path / "out").exists()
    # the bound counts the frames kept: a part of the clip within it is animated
    assert morph(monkeypatch, "animate", run, path, "-o", tmp_path / "out", "--max-frames", "100",
                 "--frames", "0:50", "--size", "16") == 0


def test_a_range_past_the_end_says_how_long_the_clip_is(run, tmp_path, monkeypatch, capsys):
    _motion_glb(run, tmp_path / "walk.glb", frames=10)
    assert morph(monkeypatch, "animate", run, tmp_path / "walk.glb", "-o", tmp_path / "out",
                 "--frames", "100:200") == 1
    err = one_line(capsys.readouterr().err)
    assert "starts at frame 100, but the clip has 10 frames (0..9)" in err and "--frames 0:10" in err
