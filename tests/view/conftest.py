"""Fixtures of the viewer tests: tiny run folders (made once per module), a server on a free port, chromium.

``screenshot(url)`` drives Debian's headless ``chromium`` with software WebGL (SwiftShader), as CI
does; tests that need it skip, saying so, when it is not installed (``apt-get install chromium``).
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

from morph.registry import register_plugin, unregister_plugin
from morph.testing.tiny_prior import TinyPrior, write_tiny_run

pytest.importorskip("viser", reason="the viewer needs viser: pip install -r requirements.txt")

CHROMIUM = os.environ.get("MORPH_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
BACKGROUND = np.array([255, 255, 255])  # viser's scene background


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture(scope="module")
def tiny_prior():
    register_plugin("geometry", TinyPrior)
    yield TinyPrior()
    unregister_plugin("geometry", TinyPrior.name)


@pytest.fixture(scope="module")
def runs(tiny_prior, tmp_path_factory) -> Path:
    """``a`` and ``b``: complete tiny runs with different textures; ``unfinished``: ``a`` without run.json."""
    parent = tmp_path_factory.mktemp("runs")
    write_tiny_run(parent / "a")
    write_tiny_run(parent / "b", coefficients=[-1.0, 1.0, 0.0, 0.0], texture_seed=7)
    shutil.copytree(parent / "a", parent / "unfinished")
    (parent / "unfinished" / "run.json").unlink()
    return parent


@pytest.fixture
def server():
    from morph.view.server import start_server

    viewer = start_server(port=free_port())
    yield viewer
    viewer.stop()


def _center_of(image: np.ndarray) -> np.ndarray:
    h, w = image.shape[:2]
    return image[h // 3: 2 * h // 3, w // 4: w // 2]  # left of the GUI panel, where the mesh is framed


def screenshot(url: str, tries: int = 4) -> np.ndarray:
    """uint8 [600, 800, 3] of ``url`` in headless chromium, retried until the scene is drawn.

    chromium's virtual time can run out before three.js has drawn the first frame of a busy page
    (the scene arrives over a websocket; on a loaded machine swiftshader draws slowly, and a shot
    can come back blank white), so an empty canvas is retried with a larger budget (15, 30, 60, 60 s).
    """
    from PIL import Image

    if not Path(CHROMIUM).is_file():
        message = f"chromium not found at {CHROMIUM} (apt-get install chromium); browser tests need it"
        if os.environ.get("MORPH_REQUIRE_BROWSER") == "1":  # CI installs it: a missing browser is a failure there
            pytest.fail(message)
        pytest.skip(message)
    image = None
    for attempt in range(tries):
        budget_ms = 15000 * min(2 ** attempt, 4)
        with tempfile.TemporaryDirectory(prefix="morph-chromium-") as profile:
            path = Path(profile) / "shot.png"
            subprocess.run([CHROMIUM, "--headless=new", "--no-sandbox", "--use-angle=swiftshader",
                            "--enable-unsafe-swiftshader", "--disable-gpu-sandbox", "--no-first-run",
                            "--disable-background-networking", "--disable-component-update", "--disable-sync",
                            f"--user-data-dir={profile}", f"--virtual-time-budget={budget_ms}",
                            "--window-size=800,600",
                            f"--screenshot={path}", url], capture_output=True, timeout=180, check=False)
            if not path.is_file():
                continue
            image = np.asarray(Image.open(path).convert("RGB"))
        if drawn_fraction(image) > 0.01:
            return image
    if image is None:
        pytest.fail(f"chromium wrote no screenshot of {url}")
    return image


def drawn_fraction(image: np.ndarray) -> float:
    """Fraction of the central region whose pixels are not the scene background."""
    center = _center_of(image).astype(np.int64)
    return float((np.abs(center - BACKGROUND).sum(axis=-1) > 30).mean())


def center_difference(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of central pixels that differ between two screenshots."""
    return float((np.abs(_center_of(a).astype(np.int64) - _center_of(b)).sum(axis=-1) > 30).mean())
