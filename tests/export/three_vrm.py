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
import subprocess
import tempfile
import threading
from pathlib import Path

import pytest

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


def run_page(site: Path, files: dict[str, Path], page: str) -> dict:
    """Serve ``page`` as ``index.html`` with ``files`` (name -> path) from ``site`` and return its RESULT."""
    chromium = os.environ.get("MORPH_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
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
        with tempfile.TemporaryDirectory(prefix="morph-chromium-") as profile:
            result = subprocess.run([chromium, "--headless=new", "--no-sandbox", "--disable-gpu",
                                     "--disable-background-networking", "--disable-component-update", "--no-first-run",
                                     "--disable-sync", f"--user-data-dir={profile}", "--virtual-time-budget=20000",
                                     "--dump-dom", f"http://127.0.0.1:{server.server_address[1]}/index.html"],
                                    capture_output=True, text=True, timeout=120)
    finally:
        server.shutdown()
        server.server_close()
    text = next((line for line in result.stdout.splitlines() if "RESULT " in line or "ERROR " in line), "")
    assert "RESULT " in text, result.stdout[-2000:] + result.stderr[-2000:]
    return json.loads(text.split("RESULT ", 1)[1].split("</pre>")[0].replace("&quot;", '"').replace("&amp;", "&"))
