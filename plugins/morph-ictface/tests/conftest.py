"""Fixtures for the ictface tests: the real ICT-FaceKit FaceXModel folder, never a copy in the repo.

The folder comes from ``$MORPH_ICT_FACEKIT`` when that names a valid FaceXModel folder, else the
shared test archive ``<repo>/../shared/data/ict-facekit/FaceXModel.tar.xz`` is unpacked once per
session (once ever with ``$MORPH_TEST_CACHE``) — or the tests are skipped with the reason.
Converted priors go to a per-session morph cache (``$MORPH_CACHE_DIR`` is set for every test
here), so the user cache is never touched and the ~6 s conversion happens once per session.
"""

from __future__ import annotations

import os
import shutil
import tarfile
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]
SHARED_ARCHIVE = REPO.parent / "shared" / "data" / "ict-facekit" / "FaceXModel.tar.xz"
NEUTRAL = "generic_neutral_mesh.obj"


def _valid(folder: Path) -> Path | None:
    for candidate in (folder, folder / "FaceXModel"):
        if (candidate / NEUTRAL).is_file() and (candidate / "vertex_indices.json").is_file():
            return candidate
    return None


def _unpack_once(root: Path) -> Path:
    """Unpack the shared archive under ``root`` unless a complete unpack is already there."""
    done = root / ".unpacked"
    if done.is_file() and _valid(root):
        return _valid(root)
    root.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".tmp-unpack-", dir=root))
    try:
        with tarfile.open(SHARED_ARCHIVE) as archive:
            extra = {"filter": "data"} if hasattr(tarfile, "data_filter") else {}
            archive.extractall(staging, **extra)
        shutil.rmtree(root / "FaceXModel", ignore_errors=True)
        os.replace(staging / "FaceXModel", root / "FaceXModel")
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    done.write_text(str(SHARED_ARCHIVE))
    return root / "FaceXModel"


@pytest.fixture(scope="session")
def facekit_dir(tmp_path_factory) -> Path:
    """The FaceXModel folder (read-only: tests must not modify it)."""
    env = os.environ.get("MORPH_ICT_FACEKIT")
    if env and _valid(Path(env)):
        return _valid(Path(env))
    if not SHARED_ARCHIVE.is_file():
        pytest.skip(f"no ICT-FaceKit model: set MORPH_ICT_FACEKIT to a FaceXModel folder or "
                    f"provide {SHARED_ARCHIVE}")
    test_cache = os.environ.get("MORPH_TEST_CACHE")
    root = Path(test_cache) / "ict-facekit" if test_cache else tmp_path_factory.mktemp("ict-facekit")
    return _unpack_once(root)


@pytest.fixture(scope="session")
def session_cache_dir(tmp_path_factory) -> Path:
    """The morph cache of this session (converted priors)."""
    return tmp_path_factory.mktemp("morph-cache")


@pytest.fixture(autouse=True)
def _morph_cache(monkeypatch, session_cache_dir):
    monkeypatch.setenv("MORPH_CACHE_DIR", str(session_cache_dir))


def _prior(folder: Path, cache: Path, **config):
    from morph_ictface import ICTFacePrior

    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("MORPH_CACHE_DIR", str(cache))
        return ICTFacePrior(ICTFacePrior.Config(path=str(folder), **config))


@pytest.fixture(scope="session")
def face_prior(facekit_dir, session_cache_dir):
    """face + head/neck (the open all-quad prefix), 100 identities."""
    return _prior(facekit_dir, session_cache_dir, submeshes=["face", "head_neck"])


@pytest.fixture(scope="session")
def default_prior(facekit_dir, session_cache_dir):
    """The default configuration: the closed face (eyeballs, mouth interior), 100 identities."""
    return _prior(facekit_dir, session_cache_dir)


@pytest.fixture(scope="session")
def full_prior(facekit_dir, session_cache_dir):
    """Every submesh (26,719 vertices), expressions under ICT's own names (the files' names)."""
    return _prior(facekit_dir, session_cache_dir, submeshes=["all"], expression_names="ict")


@pytest.fixture(scope="session")
def full_arkit_prior(facekit_dir, session_cache_dir):
    """Every submesh, expressions under ARKit's names (the default naming)."""
    return _prior(facekit_dir, session_cache_dir, submeshes=["all"])
