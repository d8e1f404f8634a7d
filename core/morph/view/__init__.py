"""The browser viewer (``morph view``, ``morph run --view``), built on viser; viser loads only when used.

* :mod:`.server` — start/stop a viser server on exactly the host and port asked for;
* :mod:`.scene` — one shape in the scene: albedo (the exported GLB), textureless, wireframe, skeleton;
* :mod:`.run_view` — a run folder with shape/expression sliders, texture menu and "save as";
* :mod:`.animation_view` — an animation folder played (Play/Pause, frame slider, skeleton);
* :mod:`.gallery` — a batch folder's rows; :mod:`.live` — the observer of a run in progress;
* :mod:`.launch` — what ``morph view PATH`` opens.
"""

from __future__ import annotations

from ..lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "start_server": "morph.view.server", "serve_until_interrupted": "morph.view.server",
    "server_url": "morph.view.server", "DEFAULT_HOST": "morph.view.server", "DEFAULT_PORT": "morph.view.server",
    "MeshScene": "morph.view.scene", "RunView": "morph.view.run_view",
    "AnimationView": "morph.view.animation_view", "Gallery": "morph.view.gallery",
    "LiveView": "morph.view.live", "open_path": "morph.view.launch", "view": "morph.view.launch"})
