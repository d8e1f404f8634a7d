"""``ICTFacePrior.fetch`` against small local archives built from the shared files (never a network)."""

from __future__ import annotations

import functools
import hashlib
import http.server
import tarfile
import threading
import zipfile

import pytest

from morph.errors import PriorFileError
from morph_ictface import DEFAULT_URL, ICTFacePrior
from morph_ictface.testing import REDUCED_EXPRESSIONS, reduced_folder

PREFIX = "ICT-FaceKit-da5f95a607f5e6b37755b38d3385d7f2853732e5"  # GitHub's archive layout


def _sha256(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def small_archive(facekit_dir, tmp_path_factory):
    """A .tar.gz of a reduced FaceXModel/ (neutral, 2 identities, 2 expressions) plus a stray file."""
    work = tmp_path_factory.mktemp("archive")
    folder = reduced_folder(facekit_dir, work / "FaceXModel")
    archive = work / "ict-facekit.tar.gz"
    with tarfile.open(archive, "w:gz", compresslevel=1, dereference=True) as package:
        for item in sorted(folder.iterdir()):
            package.add(item, arcname=f"{PREFIX}/FaceXModel/{item.name}")
        package.add(folder / "vertex_indices.json", arcname=f"{PREFIX}/README.md")
    return archive


@pytest.fixture
def http_url(small_archive):
    """The archive served by a local HTTP server thread."""
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(small_archive.parent))
    handler.log_message = lambda *args: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}/{small_archive.name}"
    server.shutdown()
    server.server_close()


def test_fetch_over_http_with_checksum_then_load(http_url, small_archive, tmp_path):
    folder = ICTFacePrior.fetch(url=http_url, dest=tmp_path, sha256=_sha256(small_archive))
    assert folder == tmp_path / "FaceXModel"
    names = {path.name for path in folder.iterdir()}
    assert {"generic_neutral_mesh.obj", "identity000.obj", "identity001.obj", "vertex_indices.json",
            "jawOpen.obj", "eyeBlink_L.obj"} <= names and "README.md" not in names
    assert [path.name for path in tmp_path.iterdir()] == ["FaceXModel"]  # no download left behind
    prior = ICTFacePrior(ICTFacePrior.Config(path=str(folder), num_identities=2))
    assert prior.num_coefficients == 2
    assert prior.topology.expression_names == ("eyeBlinkLeft", "jawOpen")  # REDUCED_EXPRESSIONS, ARKit-named


def test_checksum_mismatch_leaves_nothing(small_archive, tmp_path):
    wrong = "0" * 64
    with pytest.raises(PriorFileError) as info:
        ICTFacePrior.fetch(url=small_archive.as_uri(), dest=tmp_path, sha256=wrong)
    message = str(info.value)
    assert "sha256 mismatch" in message and wrong in message and _sha256(small_archive) in message
    assert list(tmp_path.iterdir()) == []


def test_checksum_in_the_url_fragment(small_archive, tmp_path):
    good = f"{small_archive.as_uri()}#sha256={_sha256(small_archive)}"
    assert (ICTFacePrior.fetch(url=good, dest=tmp_path / "a") / "jawOpen.obj").is_file()
    with pytest.raises(PriorFileError, match="sha256 mismatch"):
        ICTFacePrior.fetch(url=f"{small_archive.as_uri()}#sha256={'1' * 64}", dest=tmp_path / "b")


def test_zip_archives_work_and_the_digest_is_recorded(facekit_dir, tmp_path):
    archive = tmp_path / "model.zip"
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_STORED) as package:
        for name in ("generic_neutral_mesh.obj", "vertex_indices.json"):
            package.write(facekit_dir / name, f"{PREFIX}/FaceXModel/{name}")
    folder = ICTFacePrior.fetch(url=archive.as_uri(), dest=tmp_path / "out")
    neutral = "generic_neutral_mesh.obj"
    assert (folder / neutral).read_bytes() == (facekit_dir / neutral).read_bytes()
    assert _sha256(archive) in (folder / ".morph-fetch.json").read_text()


def test_archive_without_the_model(tmp_path):
    archive = tmp_path / "other.tar"
    (tmp_path / "README.md").write_text("not a face model")
    with tarfile.open(archive, "w") as package:
        package.add(tmp_path / "README.md", arcname="repo/README.md")
    with pytest.raises(PriorFileError, match="no complete FaceXModel/ folder"):
        ICTFacePrior.fetch(url=archive.as_uri(), dest=tmp_path / "out")
    assert not (tmp_path / "out" / "FaceXModel").exists()


def test_unreachable_url_is_a_clear_error(tmp_path):
    with pytest.raises(PriorFileError, match="could not download .*MORPH_ICT_FACEKIT"):
        ICTFacePrior.fetch(url=(tmp_path / "missing.tar.gz").as_uri(), dest=tmp_path / "out")


def test_an_existing_model_is_kept_unless_forced(small_archive, tmp_path):
    folder = ICTFacePrior.fetch(url=small_archive.as_uri(), dest=tmp_path)
    unreachable = (tmp_path / "gone.tar.gz").as_uri()
    assert ICTFacePrior.fetch(url=unreachable, dest=tmp_path) == folder
    with pytest.raises(PriorFileError, match="could not download"):
        ICTFacePrior.fetch(url=unreachable, dest=tmp_path, force=True)
    assert (folder / "generic_neutral_mesh.obj").is_file()  # a failed re-fetch keeps the old one


def test_default_destination_is_where_the_prior_looks(small_archive, tmp_path, monkeypatch):
    monkeypatch.setenv("MORPH_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("MORPH_ICT_FACEKIT", raising=False)
    folder = ICTFacePrior.fetch(url=small_archive.as_uri())
    assert folder == tmp_path / "cache" / "ict-facekit" / "FaceXModel"
    assert ICTFacePrior(ICTFacePrior.Config(num_identities=2)).num_coefficients == 2


def test_default_url_is_the_public_repository_at_the_tested_commit():
    assert DEFAULT_URL.startswith("https://github.com/ICT-VGL/ICT-FaceKit/archive/")
    assert "da5f95a607f5e6b37755b38d3385d7f2853732e5" in DEFAULT_URL
