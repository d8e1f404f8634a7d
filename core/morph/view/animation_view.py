"""``morph view ANIMATION``: play an animation folder (``morph animate``) in the browser.

The folder holds what it needs: ``coefficients.json`` and ``config.yaml`` rebuild the asset
(as ``morph edit`` rebuilds a run), ``clip.npz`` is the clip on it, ``textures/`` its albedo.
Each frame is posed on the CPU with morph's own skinning (:func:`morph.animation.asset.posed_vertices`,
the reference every output is checked against) and the posed vertices are sent to the scene
(:class:`~.scene.MeshScene`), so the viewer shows exactly what the GLB and USD play, without
relying on a client's skinning.

Controls: Play/Pause (plays at the clip's frame rate, in real time: frames that cannot be sent
in time are skipped, and it loops), a frame slider, the display menu and the skeleton toggle.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..animation.animate import ANIMATION_MARKER, is_animation_folder, load_clip
from ..animation.asset import asset_at_rest, posed_vertices
from ..animation.skinning import joint_world_transforms
from ..errors import RunFolderError
from ..run.folder import load_run, rebuild_prior, rest_pose_setting, verify_hashes
from .scene import DISPLAY_MODES, MeshScene, frame_camera

__all__ = ["AnimationView"]


class AnimationView:
    """The player of one animation folder on ``server``: scene, Play/Pause, frame slider, skeleton."""

    def __init__(self, server: Any, folder: str | Path, root: str = "/asset"):
        self.server, self.folder = server, Path(folder)
        if not is_animation_folder(self.folder):
            raise RunFolderError(f"{self.folder} is not a finished animation folder (no {ANIMATION_MARKER}); write one "
                             f"with `morph animate RUN MOTION -o {self.folder}`")
        self.document = json.loads((self.folder / ANIMATION_MARKER).read_text(encoding="utf-8"))
        damaged = verify_hashes(self.folder, self.document)
        if damaged:
            raise RunFolderError(f"animation folder {self.folder}: {damaged} since it was written; write it again with "
                             f"`morph animate … --overwrite`")
        self.record = load_run(self.folder, require_complete=False)
        self.prior = rebuild_prior(self.record)
        self.clip = load_clip(self.folder / "clip.npz")
        # the folder's export.rest_pose: clip.npz is relative to that rest (a T rest: re-bound)
        self.asset = asset_at_rest(self.prior, self.record.coefficients, rest_pose_setting(self.record.config),
                                   self.record.prior_name)
        self.target, self.rest, self.topology = self.asset.target, self.asset.vertices, self.asset.topology
        self.frame = 0
        self._lock = threading.RLock()  # the slider's callback re-enters show_frame's thread
        self._player: threading.Thread | None = None
        self._playing = threading.Event()
        self._gui: list[Any] = []
        self.scene = MeshScene(server, self.topology, root)
        self.scene.set_orm(self.record.orm or None)  # this shape's occlusion, the prior's regions
        self.scene.set_textures(self.record.textures or None)
        self._build_gui()
        self.show_frame(0)
        extent = posed_vertices(self.rest, self.topology, self.clip, self.target,
                                sorted({0, self.clip.num_frames // 2, self.clip.num_frames - 1}))
        frame_camera(server, extent.reshape(-1, 3))

    @property
    def num_frames(self) -> int:
        return self.clip.num_frames

    @property
    def playing(self) -> bool:
        return self._playing.is_set()

    def joints_at(self, frame: int) -> np.ndarray | None:
        """[J, 3] world joint positions at ``frame`` (None for an asset without a skeleton)."""
        if not len(self.target.joint_names):
            return None
        if not len(self.clip.joint_names):
            return np.asarray(self.target.rest_heads)
        from ..animation.clip import Clip

        one = Clip(fps=self.clip.fps, joint_names=self.clip.joint_names, rotations=self.clip.rotations[[frame]],
                   root_translation=self.clip.root_translation[[frame]])
        return joint_world_transforms(one, self.target)[0, :, :3, 3]

    def show_frame(self, frame: int) -> None:
        """Pose the scene at ``frame`` (clamped to the clip) and move the slider there."""
        frame = min(max(int(frame), 0), self.num_frames - 1)
        with self._lock:
            self.frame = frame
            verts = posed_vertices(self.rest, self.topology, self.clip, self.target, [frame])[0]
            self.scene.update(verts, self.joints_at(frame))
            self.time_label.content = f"frame {frame} / {self.num_frames - 1} · {frame / self.clip.fps:.2f} s"
            if self.slider.value != frame:
                self.slider.value = frame  # its callback sees the frame already shown and returns

    def play(self) -> None:
        if self.playing:
            return
        self._playing.set()
        self.play_button.label = "Pause"
        self._player = threading.Thread(target=self._play_loop, name="morph-view-player", daemon=True)
        self._player.start()

    def pause(self) -> None:
        self._playing.clear()
        self.play_button.label = "Play"
        if self._player is not None and self._player is not threading.current_thread():
            self._player.join(timeout=5.0)
        self._player = None

    def _play_loop(self) -> None:
        start_frame, start = self.frame, time.monotonic()
        while self._playing.is_set():
            frame = (start_frame + int((time.monotonic() - start) * self.clip.fps)) % self.num_frames
            if frame != self.frame:
                self.show_frame(frame)
            time.sleep(max(0.0, 0.5 / self.clip.fps))

    def _build_gui(self) -> None:
        gui = self.server.gui
        folder = gui.add_folder(f"Animation {self.folder.name}")
        self._gui.append(folder)
        motion = Path(self.document.get("motion", {}).get("file", "")).name
        with folder:
            gui.add_markdown(f"`{motion}` ({self.document.get('motion', {}).get('format', '?')}) on "
                             f"{self.record.prior_name}: {self.num_frames} frames at {self.clip.fps:g} fps")
            self.play_button = gui.add_button("Play")
            self.play_button.on_click(lambda _: self.pause() if self.playing else self.play())
            self.slider = gui.add_slider("Frame", min=0, max=max(self.num_frames - 1, 1), step=1, initial_value=0,
                                         disabled=self.num_frames < 2)
            self.slider.on_update(lambda _: self._slider_moved())
            self.time_label = gui.add_markdown("")
            self.display = gui.add_dropdown("Display", DISPLAY_MODES, initial_value="albedo")
            self.display.on_update(lambda _: self.scene.set_mode(self.display.value))
            self.skeleton = gui.add_checkbox("Skeleton", False, disabled=not len(self.target.joint_names))
            self.skeleton.on_update(lambda _: self.scene.show_skeleton(self.skeleton.value))

    def _slider_moved(self) -> None:
        if int(self.slider.value) != self.frame:
            self.show_frame(int(self.slider.value))

    def close(self) -> None:
        self.pause()
        for handle in self._gui:
            handle.remove()
        self.scene.remove()
