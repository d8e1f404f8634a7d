"""Fixtures of the viewer tests: tiny run folders (made once per module), a server on a free port, chromium.

``screenshot(url)`` drives Debian's headless ``chromium`` with software WebGL (SwiftShader), as CI
does; tests that need it skip, saying so, when it is not installed (``apt-get install chromium``).
"""

from __future__ import annotations

import os
import shutil
import socket
import time
from pathlib import Path

import numpy as np
import pytest

from morph.registry import register_plugin, unregister_plugin
from morph.testing.tiny_prior import TinyPrior, write_tiny_run
from tests.chromium import CHROMIUM, devtools_page

pytest.importorskip("viser", reason="the viewer needs viser: pip install -r requirements.txt")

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
    """The part of the canvas where the scene shows: below viser's notice, above the axes, left of the GUI panel."""
    h, w = image.shape[:2]
    return image[int(0.34 * h): int(0.87 * h), : int(0.575 * w)]


def screenshot(url: str, timeout_s: float = 180.0) -> np.ndarray:
    """uint8 [600, 800, 3] of ``url`` in headless chromium, taken once the scene is drawn and still.

    The scene reaches the page over viser's websocket, in real time, so chromium's
    ``--virtual-time-budget`` cannot wait for it: virtual time runs ahead while a socket is idle, and a
    loaded machine handed back a blank white shot however large the budget. Instead the page is held
    open and photographed through the DevTools protocol every 0.25 s of real time until the centre
    shows the mesh and four shots in a row (0.75 s) agree (the last shot is returned after ``timeout_s``).
    """
    if not Path(CHROMIUM).is_file():
        message = f"chromium not found at {CHROMIUM} (apt-get install chromium); browser tests need it"
        if os.environ.get("MORPH_REQUIRE_BROWSER") == "1":  # CI installs it: a missing browser is a failure there
            pytest.fail(message)
        pytest.skip(message)
    flags = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--disable-gpu-sandbox", "--window-size=800,600"]
    deadline = time.monotonic() + timeout_s
    with devtools_page(flags, deadline) as call:
        return _shoot_when_drawn(call, url, deadline)


def _shoot_when_drawn(call, url: str, deadline: float) -> np.ndarray:
    import base64
    import io

    from PIL import Image

    call("Emulation.setDeviceMetricsOverride", width=800, height=600, deviceScaleFactor=1, mobile=False)
    call("Page.navigate", url=url)
    previous = image = last_drawn = None
    still = 0  # shots in a row that show the scene and match the one before
    while time.monotonic() < deadline:
        time.sleep(0.25)
        shot = call("Page.captureScreenshot", format="png")
        image = np.asarray(Image.open(io.BytesIO(base64.b64decode(shot["data"]))).convert("RGB"))
        if drawn_fraction(image) > 0.02:
            last_drawn = image
            still = still + 1 if previous is not None and center_difference(previous, image) < 0.001 else 0
            if still == 3:
                return image
        else:
            still = 0
        previous = image
    if image is None:
        pytest.fail(f"chromium took no screenshot of {url}")
    return image if last_drawn is None else last_drawn  # a machine too slow to hold still: the latest drawn shot


def drawn_fraction(image: np.ndarray) -> float:
    """Fraction of the central region whose pixels are not the scene background."""
    center = _center_of(image).astype(np.int64)
    return float((np.abs(center - BACKGROUND).sum(axis=-1) > 30).mean())


def center_difference(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of central pixels that differ between two screenshots."""
    return float((np.abs(_center_of(a).astype(np.int64) - _center_of(b)).sum(axis=-1) > 30).mean())
