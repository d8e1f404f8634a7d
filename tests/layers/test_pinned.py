"""Pinned downloads: every file checked against its SHA-256, the target built whole, a user's folder kept,
offline and network failures in one line, and an interrupted download resumed."""

from __future__ import annotations

import hashlib
import re
import http.server
import threading
from pathlib import Path

import pytest

from morph.errors import OutputExistsError, PriorFileError
from morph.layers import PinnedFile, fetch_pinned_files, verify_pinned_files
from morph.layers.pinned import FETCH_RECORD, blob_folder
from morph.owned_folder import FolderKind

KIND = FolderKind("test-assets", ("**",), what="fetched test assets folder")
FILES = {"LICENSE.txt": b"CC0\n", "base/hair/short/short.mhclo": b"basemesh hm08\nverts 0\n1\n",
         "base/hair/short/short.obj": b"v 0 0 0\n" * 5000}
HINT = "download it by hand and set $TEST_ASSETS"


def _pinned(files: dict[str, bytes]) -> list[PinnedFile]:
    return [PinnedFile(path, len(data), hashlib.sha256(data).hexdigest()) for path, data in files.items()]


@pytest.fixture
def source(tmp_path):
    root = tmp_path / "mirror"
    for path, data in FILES.items():
        (root / path).parent.mkdir(parents=True, exist_ok=True)
        (root / path).write_bytes(data)
    return root


@pytest.fixture(autouse=True)
def _online_with_a_private_cache(monkeypatch, tmp_path):
    monkeypatch.setenv("MORPH_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("HF_HUB_OFFLINE", "0")


def _fetch(base_url: str, target: Path, files=None) -> Path:
    return fetch_pinned_files(files or _pinned(FILES), base_url, target, KIND, what="test assets", hint=HINT,
                              record={"commit": "abc"}, progress=False)


def test_a_fetch_checks_every_file_and_reuses_a_complete_folder(source, tmp_path):
    target = _fetch(source.as_uri(), tmp_path / "dest" / "assets")
    assert verify_pinned_files(target, _pinned(FILES), digests=True) == []
    assert (target / FETCH_RECORD).is_file() and (target / ".morph-folder").is_file()
    assert not any(blob_folder().iterdir())  # the verified blobs moved into place
    # complete: used as it is, nothing downloaded (the source is gone)
    assert _fetch((tmp_path / "gone").as_uri(), target) == target


def test_a_wrong_file_is_refused_naming_both_digests_and_nothing_is_put_in_place(source, tmp_path):
    (source / "LICENSE.txt").write_bytes(b"version https://git-lfs.github.com/spec/v1\n")
    target = tmp_path / "assets"
    with pytest.raises(PriorFileError, match="sha256 mismatch for .*LICENSE.txt: expected [0-9a-f]{64}, got"):
        _fetch(source.as_uri(), target)
    assert not target.exists()


def test_a_failed_fetch_keeps_what_it_verified_for_the_next_one(source, tmp_path):
    obj = source / "base/hair/short/short.obj"
    data = obj.read_bytes()
    obj.unlink()
    with pytest.raises(PriorFileError, match=f"could not download .*short.obj .*; check the network, or {re.escape(HINT)}"):
        _fetch(source.as_uri(), tmp_path / "assets")
    kept = {p.name for p in blob_folder().iterdir()}
    assert {item.sha256 for item in _pinned(FILES)[:2]} <= kept
    obj.write_bytes(data)
    (source / "LICENSE.txt").unlink()  # a second fetch must not need it again
    assert verify_pinned_files(_fetch(source.as_uri(), tmp_path / "assets"), _pinned(FILES), digests=True) == []


def test_offline_fails_in_one_line_naming_what_to_do(source, tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    with pytest.raises(PriorFileError) as error:
        _fetch(source.as_uri(), tmp_path / "assets")
    assert "\n" not in str(error.value) and "HF_HUB_OFFLINE=1" in str(error.value) and HINT in str(error.value)
    assert not (tmp_path / "assets").exists() and not (tmp_path / "cache").exists()


def test_a_folder_morph_did_not_fetch_is_kept(source, tmp_path):
    target = tmp_path / "assets"
    target.mkdir()
    (target / "notes.txt").write_text("mine")
    with pytest.raises(OutputExistsError, match="it is kept: move it away, or fetch into another --dest"):
        _fetch(source.as_uri(), target)
    assert [p.name for p in target.iterdir()] == ["notes.txt"]


class _RangeHandler(http.server.SimpleHTTPRequestHandler):
    """Serves files with ``Range: bytes=N-`` support (206), as GitHub's raw server does."""

    ranges: list[str] = []

    def log_message(self, *args):  # quiet
        pass

    def do_GET(self):
        path = Path(self.translate_path(self.path))
        if not path.is_file():
            self.send_error(404)
            return
        data = path.read_bytes()
        wanted = self.headers.get("Range")
        _RangeHandler.ranges.append(wanted or "")
        start = int(wanted.split("=")[1].rstrip("-")) if wanted else 0
        self.send_response(206 if wanted else 200)
        self.send_header("Content-Length", str(len(data) - start))
        self.end_headers()
        self.wfile.write(data[start:])


def test_an_interrupted_download_resumes_with_a_range_request(source, tmp_path):
    handler = lambda *args, **kwargs: _RangeHandler(*args, directory=str(source), **kwargs)  # noqa: E731
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        obj = _pinned(FILES)[2]
        partial = blob_folder(create=True) / f"{obj.sha256}.incomplete"
        partial.write_bytes(FILES[obj.path][:1000])  # what an interrupted fetch left
        _RangeHandler.ranges.clear()
        target = _fetch(f"http://127.0.0.1:{server.server_address[1]}", tmp_path / "assets")
        assert "bytes=1000-" in _RangeHandler.ranges
        assert verify_pinned_files(target, _pinned(FILES), digests=True) == []
    finally:
        server.shutdown()
        server.server_close()


def test_a_pinned_path_must_stay_inside_its_folder():
    with pytest.raises(ValueError, match="must be relative"):
        PinnedFile("../etc/passwd", 1, "0" * 64)
