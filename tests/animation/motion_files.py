"""Motion files for the ``morph animate`` tests, in real formats: an animated GLB from morph's own writer, and
a Live Link Face CSV.

Until the readers of those formats are installed (``morph.animation.gltf_motion``, ``.livelink``),
``use_readers`` registers the minimal readers below for them, which read exactly what these
files hold (the GLB's channels on the same asset; the CSV's ARKit columns); once the real readers
exist, the tests run through them instead.
"""

from __future__ import annotations

import csv
import importlib
from pathlib import Path

import numpy as np
import pygltflib

from morph.animation import AnimationTarget, Clip
from morph.export import accessor_array
from morph.export.udim import gltf_to_morph

__all__ = ["write_livelink_csv", "use_readers"]


def write_livelink_csv(path: Path, weights: dict[str, np.ndarray], fps: int = 30) -> Path:
    """Live Link Face layout: Timecode, BlendShapeCount, then one capitalised ARKit column per shape."""
    names = list(weights)
    frames = len(next(iter(weights.values())))
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(["Timecode", "BlendShapeCount", *[n[0].upper() + n[1:] for n in names]])
        for t in range(frames):
            timecode = f"00:00:{t // fps:02d}:{t % fps:02d}.000"
            writer.writerow([timecode, len(names), *[f"{weights[n][t]:.6f}" for n in names]])
    return path


def _read_livelink(path: Path, target: AnimationTarget) -> Clip:
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    header, body = rows[0], rows[1:]
    columns = {h[0].lower() + h[1:]: c for c, h in enumerate(header) if c >= 2}
    names = tuple(n for n in columns if n in target.expression_names)
    weights = np.array([[float(row[columns[n]]) for n in names] for row in body])
    return Clip(fps=30.0, expression_names=names, expression_weights=weights, source=f"{path.name} (livelink)")


def _read_glb(path: Path, target: AnimationTarget) -> Clip:
    gltf = pygltflib.GLTF2.load_binary(str(path))
    animation = gltf.animations[0]
    times = accessor_array(gltf, animation.samplers[0].input)
    # a target without joints keeps the file's (then ``morph animate`` refuses the skeletal clip)
    joints = list(target.joint_names) or [gltf.nodes[j].name for j in gltf.skins[0].joints]
    count = len(times)
    rotations = np.tile([0.0, 0.0, 0.0, 1.0], (count, len(joints), 1))
    root = np.zeros((count, 3))
    names, weights = (), np.zeros((0, 0))
    for channel in animation.channels:
        values = accessor_array(gltf, animation.samplers[channel.sampler].output).astype(np.float64)
        node = gltf.nodes[channel.target.node]
        if channel.target.path == "rotation":
            rotations[:, joints.index(node.name)] = np.concatenate([gltf_to_morph(values[:, :3]), values[:, 3:]], 1)
        elif channel.target.path == "translation":
            root = gltf_to_morph(values - np.asarray(node.translation)[None])
        else:
            table = values.reshape(count, -1)
            targets = gltf.meshes[0].extras["targetNames"]
            keep = [m for m, n in enumerate(targets) if n in target.expression_names and table[:, m].any()]
            names, weights = tuple(targets[m] for m in keep), table[:, keep]
    fps = float(round(1.0 / (times[1] - times[0]))) if count > 1 else 30.0
    return Clip(fps=fps, joint_names=tuple(joints), rotations=rotations, root_translation=root,
                expression_names=names, expression_weights=weights, source=f"{path.name} (gltf)")


def use_readers(monkeypatch) -> None:
    """Register the minimal readers for the formats whose real reader is not installed."""
    from morph.animation import readers

    for key, module, reader in (("gltf", "gltf_motion", _read_glb), ("livelink", "livelink", _read_livelink)):
        try:
            importlib.import_module(f"morph.animation.{module}")
        except ImportError:
            monkeypatch.setitem(readers.READERS, key, f"{__name__}:{reader.__name__}")
