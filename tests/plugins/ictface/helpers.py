"""Helpers for the ictface tests: independent OBJ reading and cheap model folders built from links."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

REDUCED_EXPRESSIONS = ("jawOpen", "eyeBlink_L")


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
