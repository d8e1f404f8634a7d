"""BVH motion capture: read any skeleton onto a morph asset, and write a morph clip as BVH.

Reading (``read_bvh``): ``HIERARCHY`` with ROOT/JOINT/End Site, OFFSET, CHANNELS (any subset and
order of ``X/Y/Zposition`` and ``X/Y/Zrotation`` per joint, degrees), then ``MOTION``,
``Frames:``, ``Frame Time:`` and one line of values per frame. A joint's local rotation is the
product of its rotation channels in the listed order (``Zrotation Yrotation Xrotation`` ->
``Rz·Ry·Rx``) about its rest, identity-rotation frame; the root's position channels are its
absolute position (the OFFSET is its rest position), as Blender and the CMU files use them;
position channels of other joints are ignored (their OFFSET is the bone).

* Axes: BVH is y-up with the character facing +z (CMU, Blender's exporter). morph is z-up,
  front −y: ``(x, y, z)_bvh -> (x, −z, y)_morph`` (the same map as glTF's, a proper rotation).
  ``up="z"`` reads a z-up, front −y file as is.
* Units: ``scale`` metres per BVH unit; ``None`` (default) picks, in this order, metres,
  centimetres, inches or millimetres, whichever makes the rest skeleton 0.8–2.5 m tall (End
  Sites included), else the factor that makes it 1.7 m. The retargeted clip does not depend on
  it (root motion is scaled by the ratio of leg lengths, in which the unit cancels); it
  matters for :func:`read_bvh_source` users and for error messages.
* Text: UTF-8, a byte-order mark skipped (read by :func:`morph.io.motion.read_motion_file`). Every
  joint has its own name (a repeated one is refused: matching is by name); ``nan``/``inf`` in the MOTION block are refused.
* Names: exact joint names where they match the target rig, else through the humanoid map
  (the file's naming is recognised among CMU, Mixamo, Unreal/game_engine and MakeHuman's).

Writing (``write_bvh``): the target's skeleton (rest heads as OFFSETs, End Sites at leaves),
root with ``Xposition Yposition Zposition Zrotation Xrotation Yrotation``, other joints with
the three rotations, in centimetres, y-up, front +z (so any BVH importer takes it).
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..atomic import write_text
from ..frames import MORPH_TO_Y_UP
from ..errors import InputFileError
from ..io.motion import MotionFile, as_motion_file
from .clip import AnimationTarget, Clip
from .retarget import SourceMotion, retarget
from .rotations import axis_angle_matrices, matrix_euler, matrix_quaternions, quaternion_matrices

__all__ = ["read_bvh", "read_bvh_source", "write_bvh", "BVH_TO_MORPH"]

#: rotation taking BVH's y-up, front +z axes to morph's z-up, front −y axes (the inverse of glTF's)
BVH_TO_MORPH = MORPH_TO_Y_UP.T
_CHANNELS = {"xposition", "yposition", "zposition", "xrotation", "yrotation", "zrotation"}
_UNITS = (("metres", 1.0), ("centimetres", 0.01), ("inches", 0.0254), ("millimetres", 0.001))
WRITE_ROTATION_ORDER = "ZXY"


@dataclass
class _Joint:
    name: str
    parent: int
    offset: np.ndarray
    channels: list[str] = field(default_factory=list)
    end_sites: list[np.ndarray] = field(default_factory=list)
    line: int = 0


class _Tokens:
    """Whitespace tokens of a BVH file with their line numbers (for error messages)."""

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.items = [(token, number) for number, line in enumerate(text.splitlines(), start=1)
                      for token in line.split()]
        self.position = 0

    def line(self) -> int:
        """Line of the last token read (the one an error is about)."""
        return self.items[min(max(self.position - 1, 0), len(self.items) - 1)][1] if self.items else 1

    def fail(self, message: str) -> InputFileError:
        return InputFileError(f"{self.path}:{self.line()}: {message}; fix the BVH file (see the BVH HIERARCHY "
                              f"layout: ROOT/JOINT name {{ OFFSET x y z CHANNELS n ... }})")

    def next(self, expected: str | None = None) -> str:
        if self.position >= len(self.items):
            raise self.fail(f"the file ends early (expected {expected or 'more'})")
        token = self.items[self.position][0]
        if expected is not None and token.upper() != expected.upper():
            raise self.fail(f"expected {expected!r}, found {token!r}")
        self.position += 1
        return token

    def number(self, what: str) -> float:
        token = self.next()
        try:
            return float(token)
        except ValueError:
            raise self.fail(f"expected a number for {what}, found {token!r}") from None


def _parse_joint(tokens: _Tokens, joints: list[_Joint], parent: int) -> None:
    name = tokens.next()
    line = tokens.line()
    earlier = next((j for j in joints if j.name == name), None)
    if earlier is not None:
        # retargeting maps joints by name: a second joint of one name would take the first one's motion
        raise InputFileError(f"{tokens.path}:{line}: joint name {name!r} is used twice (first on line "
                             f"{earlier.line}); rename one of them, every joint of a BVH file needs its own name")
    tokens.next("{")
    tokens.next("OFFSET")
    offset = np.array([tokens.number(f"{name}'s OFFSET") for _ in range(3)])
    joint = _Joint(name=name, parent=parent, offset=offset, line=line)
    index = len(joints)
    joints.append(joint)
    while True:
        keyword = tokens.next().upper()
        if keyword == "CHANNELS":
            count = tokens.number(f"{name}'s channel count")
            if count != int(count) or not 0 <= count <= 6:
                raise tokens.fail(f"joint {name!r} has {count} channels (0 to 6 allowed)")
            joint.channels = [tokens.next() for _ in range(int(count))]
            unknown = [c for c in joint.channels if c.lower() not in _CHANNELS]
            if unknown:
                raise tokens.fail(f"joint {name!r} has unknown channel {unknown[0]!r}")
        elif keyword == "JOINT":
            _parse_joint(tokens, joints, index)
        elif keyword == "END":
            tokens.next("Site")
            tokens.next("{")
            tokens.next("OFFSET")
            joint.end_sites.append(np.array([tokens.number(f"{name}'s End Site OFFSET") for _ in range(3)]))
            tokens.next("}")
        elif keyword == "}":
            return
        else:
            raise tokens.fail(f"unexpected {keyword!r} in joint {name!r}")


def _parse(motion: MotionFile) -> tuple[list[_Joint], np.ndarray, float]:
    path = motion.path
    tokens = _Tokens(path, motion.content)
    tokens.next("HIERARCHY")
    tokens.next("ROOT")
    joints: list[_Joint] = []
    _parse_joint(tokens, joints, -1)
    while tokens.position < len(tokens.items) and tokens.items[tokens.position][0].upper() == "ROOT":
        tokens.next()
        _parse_joint(tokens, joints, -1)
    tokens.next("MOTION")
    tokens.next("Frames:")
    frames = tokens.number("Frames:")
    tokens.next("Frame")
    tokens.next("Time:")
    frame_time = tokens.number("Frame Time:")
    if frames != int(frames) or frames < 1:
        raise tokens.fail(f"Frames: {frames} is not a positive whole number")
    if not frame_time > 0:
        raise tokens.fail(f"Frame Time: {frame_time} must be > 0 seconds")
    width = sum(len(j.channels) for j in joints)
    start = tokens.position
    values = tokens.items[start:]
    if len(values) != int(frames) * width:
        line = values[-1][1] if values else tokens.line()
        raise InputFileError(f"{path}:{line}: the MOTION block has {len(values)} values, but {int(frames)} frames "
                             f"of {width} channels need {int(frames) * width}; fix Frames: or the frame lines")
    try:
        data = np.array([float(v) for v, _ in values], dtype=np.float64).reshape(int(frames), width)
    except ValueError:
        bad = next((v, n) for v, n in values if not _is_number(v))
        raise InputFileError(f"{path}:{bad[1]}: {bad[0]!r} in the MOTION block is not a number; "
                             f"fix the frame line") from None
    if not np.isfinite(data).all():
        # float() reads "nan" and "inf"; they would reach the clip (and numpy's warnings) unnoticed
        bad = next((v, n) for v, n in values if not np.isfinite(float(v)))
        raise InputFileError(f"{path}:{bad[1]}: {bad[0]!r} in the MOTION block is not a finite number; "
                             f"fix the frame line (an exporter writes nan for a channel it could not solve)")
    return joints, data, 1.0 / frame_time


def bvh_frames(source: Path | MotionFile) -> tuple[int, float] | None:
    """(frames, fps) from a BVH file's ``Frames:`` and ``Frame Time:`` lines, found without parsing the frame
    lines (so a clip's length is known before it is parsed); None where the header does not say."""
    frames = None
    for line in io.StringIO(as_motion_file(source, "bvh").content):  # line by line: stops at the header's end
        key, _, value = line.strip().partition(":")
        try:
            if key.lower() == "frames":
                frames = int(float(value))
            elif key.lower() == "frame time":
                seconds = float(value)
                return (frames, 1.0 / seconds) if frames is not None and seconds > 0 else None
        except ValueError:
            return None  # a damaged header: the parser names the line
    return None


def _is_number(token: str) -> bool:
    try:
        float(token)
        return True
    except ValueError:
        return False


def _auto_scale(heights: float) -> float:
    for _, scale in _UNITS:
        if 0.8 <= heights * scale <= 2.5:
            return scale
    return 1.7 / heights if heights > 0 else 1.0


def read_bvh_source(source: Path | MotionFile, scale: float | None = None, up: str = "y") -> SourceMotion:
    """The BVH file (a path, or the :class:`~morph.io.motion.MotionFile` read from it) as a
    :class:`SourceMotion` in morph's frame (module docstring for axes and units)."""
    motion = as_motion_file(source, "bvh")
    path = motion.path
    joints, data, fps = _parse(motion)
    axes = BVH_TO_MORPH if up == "y" else np.eye(3)
    rest_local = np.array([j.offset for j in joints])
    rest = np.zeros_like(rest_local)
    tips = []
    for i, joint in enumerate(joints):
        rest[i] = rest_local[i] + (rest[joint.parent] if joint.parent >= 0 else 0.0)
        tips += [rest[i] + site for site in joint.end_sites]
    everything = np.concatenate([rest, np.array(tips).reshape(-1, 3)]) @ axes.T
    height = float(everything[:, 2].max() - everything[:, 2].min())
    if scale is None:
        scale = _auto_scale(height)
    frames = data.shape[0]
    rotations = np.tile(np.eye(3), (frames, len(joints), 1, 1))
    root_translation = np.zeros((frames, 3))
    column = 0
    for i, joint in enumerate(joints):
        order, angles, position = "", [], {}
        for channel in joint.channels:
            kind = channel.lower()
            if kind.endswith("rotation"):
                order += kind[0].upper()
                angles.append(np.radians(data[:, column]))
            else:
                position[kind[0]] = data[:, column]
            column += 1
        if order:
            matrix = np.tile(np.eye(3), (frames, 1, 1))
            for axis, angle in zip(order, angles):
                matrix = matrix @ axis_angle_matrices("XYZ".index(axis), angle)
            rotations[:, i] = axes @ matrix @ axes.T
        if joint.parent == -1 and position:
            absolute = np.stack([position.get(a, np.full(frames, joint.offset["xyz".index(a)])) for a in "xyz"], -1)
            root_translation = (absolute - joint.offset) @ axes.T * scale
    return SourceMotion(joint_names=tuple(j.name for j in joints), joint_parents=tuple(j.parent for j in joints),
                        rest_heads=rest @ axes.T * scale, rest_orientations=np.tile(np.eye(3), (len(joints), 1, 1)),
                        rotations=matrix_quaternions(rotations), root_translation=root_translation, fps=fps,
                        source=f"{path.name} (BVH)")


def read_bvh(source: Path | MotionFile, target: AnimationTarget, fps: float | None = None,
             scale: float | None = None, up: str = "y") -> Clip:
    """Read a BVH file (a path or its :class:`~morph.io.motion.MotionFile`) retargeted onto ``target``
    (:mod:`morph.animation.retarget`)."""
    file = as_motion_file(source, "bvh")
    path = file.path
    motion = read_bvh_source(file, scale=scale, up=up)
    try:
        return retarget(motion, target, fps=fps)
    except ValueError as error:
        raise InputFileError(f"{path}: {error}; rename the BVH joints to the rig's names or a known naming "
                             f"(CMU, Mixamo, Unreal, MakeHuman)") from None


def _format(values) -> str:
    return " ".join(f"{v:.6f}" for v in values)


def write_bvh(path: Path, clip: Clip, target: AnimationTarget, joint_names: dict[str, str] | None = None) -> Path:
    """Write ``clip`` on ``target``'s skeleton as BVH (centimetres, y-up, front +z), atomically.

    ``joint_names``: optional renames (target joint -> name in the file), e.g. to write a
    morph rig's motion in another naming.
    """
    if tuple(clip.joint_names) != tuple(target.joint_names):
        raise ValueError("the clip's joints must be the target's joints")
    rename = joint_names or {}
    to_bvh = MORPH_TO_Y_UP
    heads = np.asarray(target.rest_heads, dtype=np.float64) @ to_bvh.T * 100.0
    children = [[] for _ in target.joint_names]
    roots = []
    for j, parent in enumerate(target.joint_parents):
        (children[parent] if parent >= 0 else roots).append(j)
    lines = ["HIERARCHY"]
    order: list[int] = []

    def write(j: int, depth: int) -> None:
        pad = "  " * depth
        parent = target.joint_parents[j]
        offset = heads[j] - (heads[parent] if parent >= 0 else 0.0)
        lines.append(f"{pad}{'ROOT' if parent < 0 else 'JOINT'} {rename.get(target.joint_names[j], target.joint_names[j])}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {_format(offset)}")
        rotation_channels = " ".join(f"{axis}rotation" for axis in WRITE_ROTATION_ORDER)
        if parent < 0:
            lines.append(f"{pad}  CHANNELS 6 Xposition Yposition Zposition {rotation_channels}")
        else:
            lines.append(f"{pad}  CHANNELS 3 {rotation_channels}")
        order.append(j)
        for child in children[j]:
            write(child, depth + 1)
        if not children[j]:
            along = offset if np.linalg.norm(offset) > 1e-9 else np.array([0.0, 1.0, 0.0])
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET {_format(0.25 * along)}", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    for root in roots:
        write(root, 0)
    matrices = to_bvh @ quaternion_matrices(clip.rotations) @ to_bvh.T          # [T, J, 3, 3] BVH frame
    angles = np.degrees(matrix_euler(matrices, WRITE_ROTATION_ORDER))            # [T, J, 3]
    root_positions = (clip.root_translation @ to_bvh.T) * 100.0                   # [T, 3]
    lines += ["MOTION", f"Frames: {clip.num_frames}", f"Frame Time: {1.0 / clip.fps:.8f}"]
    for t in range(clip.num_frames):
        values = []
        for j in order:
            if target.joint_parents[j] < 0:
                values += list(heads[j] + root_positions[t])
            values += list(angles[t, j])
        lines.append(_format(values))
    path = Path(path)
    write_text(path, "\n".join(lines) + "\n")
    return path

