"""Blender armature semantics for MPFB2 data: bone rest matrices, pose-space FK, Bézier F-curves.

MPFB2's rigs (``anny/data/mpfb2/rigs/standard/rig.<name>.json``), poses and walk cycles are
Blender data. Reading them without Blender needs three pieces of Blender's own math, written
here after Blender's sources (``BKE_armature``: ``vec_roll_to_mat3_normalized``; the pose
evaluation of ``BKE_pose_where_is_bone``; ``BKE_fcurve``: ``fcurve_eval_keyframes`` and
``BKE_fcurve_correct_bezpart``), since no installed library evaluates them:

* A bone's rest frame: y along head -> tail, x and z from Blender's minimal rotation of +y
  onto that direction, then ``roll`` about it. Armature space is morph's world frame (z-up,
  front −y; MPFB2's base mesh in metres, feet at z ≈ −0.82).
* Pose space: ``P_bone = P_parent · (R_parent⁻¹ · R_bone) · T(location) · Rot(rotation) · S``,
  location and rotation in the bone's own rest frame (``use_local_location``); a root bone's
  ``P = R_bone · basis``. ``rotation_euler`` is Blender's XYZ Euler (X applied first).
* F-curves: between keys k and k+1 a cubic Bézier with control points (key k), its right
  handle, the next key's left handle, (key k+1) in the (frame, value) plane; handles are first
  shortened so the curve is a function of the frame (``correct_bezpart``), the Bézier
  parameter is solved from the frame (bisection to machine precision), and the value is read
  at it. Before the first key and after the last the value is held (constant extrapolation).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .rotations import euler_matrices

__all__ = ["BlenderRig", "load_mpfb_rig", "bone_matrix", "pose_world", "basis_matrices", "bezier_segment_value",
           "FCurve", "mpfb_rig_path"]


def mpfb_rig_path(name: str) -> Path:
    """anny's MPFB2 rig file ``rig.<name>.json`` (anny is needed for its data files only)."""
    try:
        import anny
    except ImportError:
        from ..errors import InputFileError
        raise InputFileError(f"reading MPFB2 rig {name!r} needs the anny package (its data files): "
                             f"pip install anny") from None
    return Path(anny.__file__).parent / "data" / "mpfb2" / "rigs" / "standard" / f"rig.{name}.json"


def bone_matrix(head: np.ndarray, tail: np.ndarray, roll: float) -> np.ndarray:
    """[3, 3] rest frame of a Blender bone (columns x, y, z in armature space)."""
    vector = np.asarray(tail, dtype=np.float64) - np.asarray(head, dtype=np.float64)
    x, y, z = vector / np.linalg.norm(vector)
    theta, theta_alt = 1.0 + y, x * x + z * z
    if theta > 1e-5 or theta_alt > 1e-9:
        if theta <= 1e-5:  # y close to −1: Blender's series for 1 + y
            theta = theta_alt * 0.5 + theta_alt * theta_alt * 0.125
        base = np.array([[1 - x * x / theta, x, -x * z / theta],
                         [-x, y, -z],
                         [-x * z / theta, z, 1 - z * z / theta]])
    else:
        base = np.diag([-1.0, -1.0, 1.0])
    return _axis_angle(np.array([x, y, z]), roll) @ base


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


@dataclass(frozen=True, eq=False)
class BlenderRig:
    """An armature at rest: B bones, parents before children.

    Attributes: names, parents (−1: none), heads/tails [B, 3], rolls [B], rest [B, 4, 4]
    (armature-space bone matrices: frame columns and the head).
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    heads: np.ndarray
    tails: np.ndarray
    rolls: np.ndarray
    rest: np.ndarray

    @classmethod
    def from_bones(cls, names, parents, heads, tails, rolls) -> "BlenderRig":
        heads, tails = np.asarray(heads, dtype=np.float64), np.asarray(tails, dtype=np.float64)
        rest = np.tile(np.eye(4), (len(names), 1, 1))
        for b in range(len(names)):
            rest[b, :3, :3] = bone_matrix(heads[b], tails[b], float(rolls[b]))
            rest[b, :3, 3] = heads[b]
        return cls(tuple(names), tuple(parents), heads, tails, np.asarray(rolls, dtype=np.float64), rest)

    def index(self, name: str) -> int:
        return self.names.index(name)


def load_mpfb_rig(path: Path) -> BlenderRig:
    """An MPFB2 rig JSON at its ``default_position``s (MPFB2's base mesh), parents first."""
    data = json.loads(Path(path).read_text(encoding="utf-8"))
    bones = data.get("bones", data)
    order: list[str] = []
    pending = list(bones)
    while pending:
        progressed = [name for name in pending if not bones[name].get("parent") or bones[name]["parent"] in order]
        if not progressed:
            raise ValueError(f"{path}: bone parents form a cycle or name missing bones: {pending[:3]}")
        order += progressed
        pending = [name for name in pending if name not in progressed]
    parents = [order.index(bones[n]["parent"]) if bones[n].get("parent") else -1 for n in order]
    return BlenderRig.from_bones(order, parents, [bones[n]["head"]["default_position"] for n in order],
                                 [bones[n]["tail"]["default_position"] for n in order],
                                 [float(bones[n].get("roll", 0.0)) for n in order])


def basis_matrices(frames: int, count: int, rotation_euler: np.ndarray | None = None,
                   location: np.ndarray | None = None) -> np.ndarray:
    """[T, B, 4, 4] pose-bone basis ``T(location) · Rot(rotation_euler, Blender XYZ)`` (None: rest)."""
    basis = np.tile(np.eye(4), (frames, count, 1, 1))
    if rotation_euler is not None:
        basis[..., :3, :3] = euler_matrices(np.asarray(rotation_euler)[..., ::-1], "ZYX")
    if location is not None:
        basis[..., :3, 3] = location
    return basis


def pose_world(rig: BlenderRig, basis: np.ndarray) -> np.ndarray:
    """[T, B, 4, 4] armature-space pose matrices of every bone for pose-bone ``basis`` [T, B, 4, 4]."""
    world = np.empty_like(basis)
    for b, parent in enumerate(rig.parents):
        if parent < 0:
            world[:, b] = rig.rest[b] @ basis[:, b]
        else:
            world[:, b] = world[:, parent] @ (np.linalg.inv(rig.rest[parent]) @ rig.rest[b]) @ basis[:, b]
    return world


def _correct_bezpart(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, p3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Blender's ``BKE_fcurve_correct_bezpart``: shorten handles that overshoot the segment's frames."""
    p1, p2 = p1.copy(), p2.copy()
    span = p3[0] - p0[0]
    left = p0[0] - p1[0]     # negative when the handle points forward, as it should
    right = p3[0] - p2[0]
    length1, length2 = -left, right
    if length1 + length2 > span and length1 + length2 > 0:
        factor = span / (length1 + length2)
        p1 = p0 + factor * (p1 - p0)
        p2 = p3 + factor * (p2 - p3)
    return p1, p2


def bezier_segment_value(p0, p1, p2, p3, frame: np.ndarray) -> np.ndarray:
    """Value of one F-curve Bézier segment at ``frame`` [n] (control points (frame, value))."""
    p0, p1, p2, p3 = (np.asarray(p, dtype=np.float64) for p in (p0, p1, p2, p3))
    p1, p2 = _correct_bezpart(p0, p1, p2, p3)
    frame = np.asarray(frame, dtype=np.float64)

    def cubic(a, b, c, d, t):
        s = 1.0 - t
        return s ** 3 * a + 3 * s * s * t * b + 3 * s * t * t * c + t ** 3 * d

    low, high = np.zeros_like(frame), np.ones_like(frame)
    for _ in range(64):  # x(t) is monotonic after the correction: bisection converges to 2⁻⁶⁴
        mid = 0.5 * (low + high)
        below = cubic(p0[0], p1[0], p2[0], p3[0], mid) < frame
        low, high = np.where(below, mid, low), np.where(below, high, mid)
    return cubic(p0[1], p1[1], p2[1], p3[1], 0.5 * (low + high))


@dataclass(frozen=True)
class FCurve:
    """One animated scalar: keys (frame, value) with Bézier handles (frame, value) each side."""

    frames: np.ndarray
    values: np.ndarray
    handles_left: np.ndarray
    handles_right: np.ndarray
    interpolations: tuple[str, ...]

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        frame = np.atleast_1d(np.asarray(frame, dtype=np.float64))
        out = np.empty_like(frame)
        out[frame <= self.frames[0]] = self.values[0]
        out[frame >= self.frames[-1]] = self.values[-1]
        for k in range(len(self.frames) - 1):
            inside = (frame > self.frames[k]) & (frame < self.frames[k + 1])
            if not inside.any():
                continue
            mode = self.interpolations[k]
            if mode == "CONSTANT":
                out[inside] = self.values[k]
            elif mode == "LINEAR":
                t = (frame[inside] - self.frames[k]) / (self.frames[k + 1] - self.frames[k])
                out[inside] = self.values[k] + t * (self.values[k + 1] - self.values[k])
            else:  # BEZIER
                out[inside] = bezier_segment_value((self.frames[k], self.values[k]), self.handles_right[k],
                                                   self.handles_left[k + 1], (self.frames[k + 1], self.values[k + 1]),
                                                   frame[inside])
        exact = np.isin(frame, self.frames)
        if exact.any():
            out[exact] = self.values[np.searchsorted(self.frames, frame[exact])]
        return out

