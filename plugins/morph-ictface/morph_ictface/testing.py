"""Helpers for the ictface tests: independent OBJ reading, cheap model folders built from links, a face capture."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from morph.animation.livelink import LIVELINK_BLENDSHAPE_COLUMNS, LIVELINK_ROTATION_COLUMNS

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


FRAMES = 90  # 1.5 s at 60 fps: the timecode crosses a second, so the rate is read from the file


def write_capture(path, frames: int = FRAMES):
    """A Live Link Face take (all 52 + rotation columns): jawOpen ramps 0 -> 1, eyeBlinkLeft is 1 on
    frames 30..49, browInnerUp 0.5 throughout, the rest 0. Returns the [T, 52] values."""
    values = np.zeros((frames, 52))
    values[:, LIVELINK_BLENDSHAPE_COLUMNS.index("JawOpen")] = np.round(np.linspace(0, 1, frames), 4)
    values[30:50, LIVELINK_BLENDSHAPE_COLUMNS.index("EyeBlinkLeft")] = 1.0
    values[:, LIVELINK_BLENDSHAPE_COLUMNS.index("BrowInnerUp")] = 0.5
    header = ["Timecode", "BlendShapeCount", *LIVELINK_BLENDSHAPE_COLUMNS, *LIVELINK_ROTATION_COLUMNS]
    lines = [",".join(header)]
    for t in range(frames):
        position = 40 + t + 0.3 + 0.2 * np.sin(t)  # frames of a 60 fps timecode from 10:04:07:00, sub-frame jitter
        second, frame = divmod(position, 60)
        lines.append(f"10:04:{7 + int(second):02d}:{frame:06.3f},61,"
                     + ",".join(f"{v:g}" for v in values[t]) + "," + ",".join(["0.01"] * 9))
    path.write_text("\n".join(lines) + "\n")
    return values
