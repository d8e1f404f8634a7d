"""Ctrl-C on a real `morph animate` process: the folder is built under a temporary name, so one or two
Ctrl-C leave no animation folder (or the earlier one, whole, with --overwrite), exit 130, no traceback."""

from __future__ import annotations

import pytest

from morph.testing.tiny_prior import write_tiny_run
from morph_cli.testing import WAIT_S, MorphProcess, folder_hash, no_half_written

from .test_animate import _motion_glb, plugins  # noqa: F401  (fixture)

pytestmark = pytest.mark.slow  # Python processes that import torch: ~10 s apiece on 2 cores


@pytest.mark.parametrize("presses", [1, 2])
def test_ctrl_c_during_animate_keeps_the_earlier_folder_whole(plugins, tmp_path, presses):  # noqa: F811
    run = write_tiny_run(tmp_path / "run")
    _motion_glb(run, tmp_path / "walk.glb", frames=4000)
    out = tmp_path / "anim"
    args = ["animate", run, tmp_path / "walk.glb", "-o", out, "--size", "64"]
    first = MorphProcess(tmp_path, *args)
    assert first.process.wait(timeout=WAIT_S) == 0, first.stderr()
    before = folder_hash(out)

    again = MorphProcess(tmp_path, *args, "--overwrite")
    again.wait_for(tmp_path, lambda p: any(p.glob(".tmp-anim.*")))  # the new folder is being built
    code = again.ctrl_c(presses)
    err = again.stderr()
    assert code == 130, err
    assert "Traceback" not in err
    assert folder_hash(out) == before  # the earlier animation, byte for byte
    assert no_half_written(tmp_path) == []
