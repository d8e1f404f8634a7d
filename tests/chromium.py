"""Headless Chromium held open and driven through the DevTools protocol, in real time.

A page that gets its content over the network — viser's scene over a websocket, a VRM file over HTTP —
does not wait for chromium's ``--virtual-time-budget``: virtual time runs ahead while a socket is idle,
and a loaded machine handed back a blank shot (the viewer tests) or a DOM dumped before the page's
script had written its result (the three-vrm tests). :func:`devtools_page` opens ``about:blank`` with
``--remote-debugging-port=0`` and yields ``call(method, **params)``: the caller navigates and polls
(``Page.captureScreenshot``, ``Runtime.evaluate``) in real time until what it waits for is there.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Callable, Iterator, Sequence

import pytest

__all__ = ["CHROMIUM", "devtools_page"]

CHROMIUM = os.environ.get("MORPH_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
#: DevTools' answer while a navigation swaps the page's renderer process (seen once under load): transient
DETACHED = "Not attached to an active page"


@contextlib.contextmanager
def devtools_page(flags: Sequence[str], deadline: float) -> Iterator[Callable[..., dict]]:
    """``call(method, **params) -> result`` on one page of a headless chromium started with ``flags`` (beside
    the headless, profile and debugging-port flags); every wait ends at ``deadline`` (``time.monotonic()``)."""
    from websockets.sync.client import connect

    with tempfile.TemporaryDirectory(prefix="morph-chromium-") as profile:
        browser = subprocess.Popen(
            [CHROMIUM, "--headless=new", "--no-sandbox", "--no-first-run", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", "--remote-debugging-port=0",
             f"--user-data-dir={profile}", *flags, "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            port_file = Path(profile) / "DevToolsActivePort"  # chromium writes its debugging port here once it listens
            while not port_file.is_file() or not port_file.read_text().strip():
                if time.monotonic() > deadline:
                    pytest.fail("chromium did not open its debugging port")
                time.sleep(0.1)
            port = int(port_file.read_text().split()[0])
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=30) as answer:
                page = next(target for target in json.load(answer) if target["type"] == "page")
            numbers = iter(range(1, 1_000_000))
            with connect(page["webSocketDebuggerUrl"], max_size=None, open_timeout=30) as socket:
                def send(method: str, params: dict) -> dict:
                    number = next(numbers)
                    socket.send(json.dumps({"id": number, "method": method, "params": params}))
                    while True:  # events arrive between answers; skip them
                        message = json.loads(socket.recv(timeout=max(1.0, deadline - time.monotonic())))
                        if message.get("id") == number:
                            return message

                def call(method: str, **params) -> dict:
                    message = send(method, params)
                    # while a navigation swaps the page's renderer process the page is briefly detached: ask again
                    while "error" in message and DETACHED in str(message["error"]) and time.monotonic() < deadline:
                        time.sleep(0.25)
                        message = send(method, params)
                    if "error" in message:
                        pytest.fail(f"chromium refused {method}: {message['error']}")
                    return message.get("result", {})

                yield call
        finally:
            browser.terminate()
            try:
                browser.wait(timeout=20)
            except subprocess.TimeoutExpired:
                browser.kill()
                browser.wait()
