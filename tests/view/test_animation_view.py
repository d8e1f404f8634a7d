"""``morph view ANIMATION``: Play/Pause, the frame slider and the skeleton, posed by morph's own skinning."""

from __future__ import annotations

import time

import numpy as np
import pytest

from morph.animation.animate import animate_run
from morph.animation.asset import asset_target, posed_vertices, rest_vertices
from morph.export import write_glb
from morph.run.folder import load_run
from morph.view.server import server_url

from tests.animation.clips import swing_clip

from .conftest import center_difference, drawn_fraction, screenshot


@pytest.fixture(scope="module")
def animation(runs, tiny_prior, tmp_path_factory):
    """An animation folder of run ``a``: 12 frames at 30 fps, the house swinging and travelling 0.3 m."""
    folder = tmp_path_factory.mktemp("animation")
    record = load_run(runs / "a")
    target = asset_target(tiny_prior, record.coefficients)
    clip = swing_clip(target, frames=12, fps=30.0, travel=0.3, expressions={"roofUp": (0.0, 1.0)})
    write_glb(folder / "motion.glb", rest_vertices(tiny_prior, record.coefficients), tiny_prior.topology, None,
              target.rest_heads, animation=clip)
    animate_run(runs / "a", folder / "motion.glb", folder / "played", size=16)
    return folder / "played", clip, target, rest_vertices(tiny_prior, record.coefficients)


def test_the_frame_slider_poses_the_mesh_and_skeleton_as_morphs_skinning(server, animation, tiny_prior):
    from morph.view.launch import open_path

    folder, clip, target, rest = animation
    view = open_path(server, folder)
    assert type(view).__name__ == "AnimationView" and view.num_frames == 12
    expected = posed_vertices(rest, tiny_prior.topology, view.clip, target)
    np.testing.assert_allclose(view.scene.served_vertices, expected[0], atol=1e-5)
    view.slider.value = 7  # what dragging the slider sends
    assert view.frame == 7
    np.testing.assert_allclose(view.scene.served_vertices, expected[7], atol=1e-5)
    assert np.abs(expected[7] - expected[0]).max() > 0.02
    view.skeleton.value = True
    bones = np.asarray(view.scene._bones.points)
    root = target.rest_heads[0] + clip.root_translation[7]
    assert bones.shape == (9, 2, 3)
    np.testing.assert_allclose(bones[0, 0], root, atol=1e-5)  # the first bone starts at the root, travelled
    assert "frame 7 / 11" in view.time_label.content
    view.close()


def test_play_advances_in_real_time_and_pause_stops(server, animation):
    from morph.view.animation_view import AnimationView

    view = AnimationView(server, animation[0])
    view.play_button.value = True  # a click
    assert view.playing and view.play_button.label == "Pause"
    started, deadline = time.monotonic(), time.monotonic() + 10.0
    while view.frame < 3 and time.monotonic() < deadline:  # 30 fps: frame 3 after 0.1 s
        time.sleep(0.01)
    assert view.frame >= 3 and time.monotonic() - started >= 3 / 30 - 0.01  # advancing, not faster than real time
    view.play_button.value = True
    assert not view.playing and view.play_button.label == "Play"
    stopped = view.frame
    assert view.slider.value == stopped
    time.sleep(0.15)
    assert view.frame == stopped
    view.close()


def test_a_damaged_animation_folder_is_refused(server, animation, tmp_path):
    import shutil

    from morph.errors import MorphError
    from morph.view.animation_view import AnimationView

    copy = tmp_path / "copy"
    shutil.copytree(animation[0], copy)
    (copy / "clip.npz").write_bytes(b"not a clip")
    with pytest.raises(MorphError, match="clip.npz has changed"):
        AnimationView(server, copy)


@pytest.mark.slow
def test_the_browser_draws_another_pose_at_another_frame(server, animation, tmp_path):
    from PIL import Image

    from morph.view.animation_view import AnimationView

    view = AnimationView(server, animation[0])
    first = screenshot(server_url(server))
    Image.fromarray(first).save(tmp_path / "first.png")
    assert drawn_fraction(first) > 0.02, f"no mesh in the middle of the canvas ({tmp_path / 'first.png'})"
    view.show_frame(11)
    last = screenshot(server_url(server))
    Image.fromarray(last).save(tmp_path / "last.png")
    assert center_difference(first, last) > 0.01, f"frames 0 and 11 look the same ({tmp_path})"
    view.close()
