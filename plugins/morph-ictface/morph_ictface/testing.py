"""What tests of the ictface prior share: the real FaceXModel folder found (or unpacked) once, independent
OBJ reading, cheap model folders built from links (a Live Link Face capture: :mod:`morph.testing.livelink`).

Never a copy of ICT-FaceKit in a repository: :func:`facekit_folder` takes ``$MORPH_ICT_FACEKIT`` or
unpacks an archive the caller names (this repository's tests: ``../shared/data/ict-facekit``).
"""

from __future__ import annotations

import json
import os
import shutil
import tarfile
import tempfile
from pathlib import Path

import numpy as np

REDUCED_EXPRESSIONS = ("jawOpen", "eyeBlink_L")
NEUTRAL = "generic_neutral_mesh.obj"


def _valid(folder: Path) -> Path | None:
    for candidate in (folder, folder / "FaceXModel"):
        if (candidate / NEUTRAL).is_file() and (candidate / "vertex_indices.json").is_file():
            return candidate
    return None


def _unpack_once(archive: Path, root: Path) -> Path:
    """Unpack ``archive`` under ``root`` unless a complete unpack is already there."""
    done = root / ".unpacked"
    if done.is_file() and _valid(root):
        return _valid(root)
    root.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".tmp-unpack-", dir=root))
    try:
        with tarfile.open(archive) as opened:
            extra = {"filter": "data"} if hasattr(tarfile, "data_filter") else {}
            opened.extractall(staging, **extra)
        shutil.rmtree(root / "FaceXModel", ignore_errors=True)
        os.replace(staging / "FaceXModel", root / "FaceXModel")
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    done.write_text(str(archive))
    return root / "FaceXModel"


def facekit_folder(archive: Path, scratch) -> Path:
    """The FaceXModel folder for a test session (read-only: tests must not modify it).

    ``$MORPH_ICT_FACEKIT`` when it names a valid FaceXModel folder; else ``archive``
    (``FaceXModel.tar.xz``) unpacked once per session under ``scratch()`` (a callable giving a fresh
    folder, e.g. ``lambda: tmp_path_factory.mktemp("ict-facekit")``), or once ever under
    ``$MORPH_TEST_CACHE``; the test is skipped, with the reason, when neither exists.
    """
    import pytest

    env = os.environ.get("MORPH_ICT_FACEKIT")
    if env and _valid(Path(env)):
        return _valid(Path(env))
    if not Path(archive).is_file():
        pytest.skip(f"no ICT-FaceKit model: set MORPH_ICT_FACEKIT to a FaceXModel folder or provide {archive}")
    test_cache = os.environ.get("MORPH_TEST_CACHE")
    root = Path(test_cache) / "ict-facekit" if test_cache else Path(scratch())
    return _unpack_once(Path(archive), root)


def obj_vertices(path: Path) -> np.ndarray:
    """[N, 3] float64 ``v`` lines of an OBJ, read line by line (independent of the plugin's parser)."""
    with open(path) as handle:
        return np.array([line.split()[1:4] for line in handle if line.startswith("v ")], dtype=float)


def obj_faces(path: Path) -> tuple[list[list[int]], list[list[int]], np.ndarray]:
    """(0-based vertex indices per face, UV indices per face, vt [T, 2]) of an OBJ."""
    faces, face_uvs, uvs = [], [], []
    with open(path) as handle:
        for line in handle:
            if line.startswith("f "):
                corners = [corner.split("/") for corner in line.split()[1:]]
                faces.append([int(c[0]) - 1 for c in corners])
                face_uvs.append([int(c[1]) - 1 for c in corners])
            elif line.startswith("vt "):
                uvs.append(line.split()[1:3])
    return faces, face_uvs, np.array(uvs, dtype=float)


def linked_copy(source: Path, target: Path, skip=()) -> Path:
    """A FaceXModel folder of symbolic links to every file of ``source`` (cheap) but ``skip``."""
    target.mkdir(parents=True, exist_ok=True)
    for item in source.iterdir():
        if item.name in skip:
            continue
        (target / item.name).symlink_to(item)
    return target


def reduced_folder(source: Path, target: Path, num_identities: int = 2) -> Path:
    """A deliberately reduced model: neutral, ``num_identities`` identities, two expressions.

    Its ``vertex_indices.json`` lists only the two expressions it has (written fresh, other keys kept).
    """
    target.mkdir(parents=True, exist_ok=True)
    names = ["generic_neutral_mesh.obj"] + [f"identity{k:03d}.obj" for k in range(num_identities)]
    names += [f"{name}.obj" for name in REDUCED_EXPRESSIONS]
    for name in names:
        (target / name).symlink_to(source / name)
    indices = json.loads((source / "vertex_indices.json").read_text())
    indices["expressions"] = list(REDUCED_EXPRESSIONS)
    (target / "vertex_indices.json").write_text(json.dumps(indices))
    return target
