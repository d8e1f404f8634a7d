"""Fixtures for the ictface tests: the real ICT-FaceKit FaceXModel folder, never a copy in the repo.

The folder comes from ``$MORPH_ICT_FACEKIT`` when that names a valid FaceXModel folder, else the
shared test archive ``<repo>/../shared/data/ict-facekit/FaceXModel.tar.xz`` is unpacked once per
session (once ever with ``$MORPH_TEST_CACHE``) — or the tests are skipped with the reason.
Converted priors go to a per-session morph cache (``$MORPH_CACHE_DIR`` is set for every test
here), so the user cache is never touched and the ~6 s conversion happens once per session.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from morph_ictface.testing import facekit_folder

REPO = Path(__file__).resolve().parents[3]
SHARED_ARCHIVE = REPO.parent / "shared" / "data" / "ict-facekit" / "FaceXModel.tar.xz"


@pytest.fixture(scope="session")
def facekit_dir(tmp_path_factory) -> Path:
    """The FaceXModel folder (read-only: tests must not modify it)."""
    return facekit_folder(SHARED_ARCHIVE, lambda: tmp_path_factory.mktemp("ict-facekit"))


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
