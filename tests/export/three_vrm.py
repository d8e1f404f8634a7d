"""The headless-Chromium harness of the three-vrm tests: serve a page and a VRM file, read back its RESULT.

three-vrm is found in ``$MORPH_THREE_VRM`` (a folder whose ``node_modules`` holds ``three`` and
``@pixiv/three-vrm``: ``npm install --prefix DIR three @pixiv/three-vrm``), else beside the glTF
validator; without it, or without Chromium, a test skips (CI sets ``MORPH_REQUIRE_THREE_VRM=1``,
which turns the skip into a failure). A page prints ``RESULT <json>`` (or ``ERROR …``) into its DOM.
"""

from __future__ import annotations

import functools
import http.server
import json
import os
import shutil
import threading
import time
from pathlib import Path

import pytest

from tests.chromium import CHROMIUM, devtools_page

__all__ = ["IMPORT_MAP", "three_vrm_folder", "run_page"]

#: the page head that makes ``three``, its addons and ``@pixiv/three-vrm`` importable
IMPORT_MAP = """<script type="importmap">{"imports": {"three": "/node_modules/three/build/three.module.js",
  "three/addons/": "/node_modules/three/examples/jsm/",
  "@pixiv/three-vrm": "/node_modules/@pixiv/three-vrm/lib/three-vrm.module.js"}}</script>"""


def three_vrm_folder() -> Path | None:
    for candidate in (os.environ.get("MORPH_THREE_VRM"), os.environ.get("MORPH_GLTF_VALIDATOR")):
        if candidate and (Path(candidate) / "node_modules" / "@pixiv" / "three-vrm").is_dir() and \
                (Path(candidate) / "node_modules" / "three").is_dir():
            return Path(candidate)
    return None


def _skip_or_fail(message: str):
    if os.environ.get("MORPH_REQUIRE_THREE_VRM") == "1":
        pytest.fail(message)
    pytest.skip(message)


def run_page(site: Path, files: dict[str, Path], page: str, timeout_s: float = 180.0) -> dict:
    """Serve ``page`` as ``index.html`` with ``files`` (name -> path) from ``site`` and return its RESULT."""
    chromium = CHROMIUM
    tools = three_vrm_folder()
    if tools is None:
        _skip_or_fail("@pixiv/three-vrm not found: npm install --prefix DIR three @pixiv/three-vrm and set "
                      "MORPH_THREE_VRM=DIR")
    if not Path(chromium).is_file():
        _skip_or_fail(f"chromium not found at {chromium} (apt-get install chromium)")
    site.mkdir(parents=True, exist_ok=True)
    (site / "node_modules").symlink_to(tools / "node_modules")
    for name, path in files.items():
        shutil.copyfile(path, site / name)
    (site / "index.html").write_text(page)
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(site))
    handler.log_message = lambda *args: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        text = _result_text(f"http://127.0.0.1:{server.server_address[1]}/index.html", time.monotonic() + timeout_s)
    finally:
        server.shutdown()
        server.server_close()
    assert text.startswith("RESULT "), text[-2000:]
    return json.loads(text.split("RESULT ", 1)[1])


def _result_text(url: str, deadline: float) -> str:
    """The page's ``<pre id="out">`` text once it starts with RESULT or ERROR, polled in real time through the
    DevTools protocol (:mod:`tests.chromium`: the VRM arrives over HTTP, which chromium's virtual time does not
    wait for — a dumped DOM once came back before the script had written its result); the latest text at
    ``deadline``."""
    text = ""
    with devtools_page(["--disable-gpu"], deadline) as call:
        call("Page.navigate", url=url)
        while time.monotonic() < deadline:
            time.sleep(0.25)
            answer = call("Runtime.evaluate", expression="(document.getElementById('out') || {}).textContent || ''",
                          returnByValue=True)
            text = str(answer.get("result", {}).get("value", ""))
            if text.startswith(("RESULT ", "ERROR ")):
                return text
    return text
