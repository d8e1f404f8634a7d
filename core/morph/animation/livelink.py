"""Live Link Face CSV: an ARKit face capture as a clip of expression weights, and back.

The layout (Epic's Live Link Face app records it; Unreal and other tools import it)::

    Timecode,BlendShapeCount,EyeBlinkLeft,EyeLookDownLeft,…,TongueOut,HeadYaw,HeadPitch,…
    18:20:31:52.128,61,0.0914,0.1379,…

* ``Timecode``: ``HH:MM:SS:FF.fff`` — hours, minutes, seconds, the frame within the second
  (``FF``, counted at the timecode rate R) and the fraction of a frame (``.fff``, sub-frame).
  A row's time is ``3600·HH + 60·MM + SS + FF.fff / R`` seconds.
* ``BlendShapeCount``: the number of value columns the app wrote (61 with the head and eye
  rotations); not needed to read the file and not checked.
* One column per ARKit blend shape, ARKit's name with a capital first letter (``EyeBlinkLeft``),
  values in [0, 1]. Recordings carry further columns after the 52: the head's and each eye's
  yaw/pitch/roll (``HeadYaw``, ``LeftEyePitch``, …).

Reading (:func:`read_livelink_csv`):

* Columns map to the target's expression names by ARKit name, the case of the first letter
  aside; on an asset named in ICT FaceKit's way (``eyeBlink_L``) through
  :data:`morph.rigs.arkit.ICT_FACEKIT` (ARKit's ``browInnerUp`` drives both ICT halves with
  its weight, whose sum is ARKit's shape). Shapes the asset lacks (``tongueOut`` on ictface) and
  columns morph does not use are named in the clip's ``source``.
* Frame rate. R is the rate the ``FF`` field counts at: given as ``timecode_rate``, or read from the file
  as the smallest standard timecode rate (24, 25, 30, 48, 50, 60, 100, 120) above the largest
  ``FF`` — which needs the recording to cross at least one whole second of timecode (``FF`` then
  runs up to R − 1); for a take within one second R is assumed to be 60 (Live Link Face's
  default capture rate; 100 or 120 when ``FF`` reaches 60), and ``source`` says so. Consecutive rows are
  one clip frame apart at their median interval: each row's frame number is the previous one's
  plus its interval in such frames, rounded (sub-frame jitter never drifts), and the clip's rate
  is the least-squares slope of frame number over time, rounded to an integer when within 1 %
  (Live Link Face writes one row per frame, so that is R: 60 for its default 60 fps capture).
* Frames a recording dropped (an interval of two or more frames) are filled by linear
  interpolation between their neighbours; a row on an already-filled frame replaces it (both
  counted in ``source``). Weights are clipped to [0, 1].
* Head and eye rotation columns are ignored (said in ``source``): the clip drives blend shapes
  only, so a face capture never moves a body's joints.

Parsing uses the standard ``csv`` module (in :mod:`morph.io.motion`, which reads the file); the
timecode arithmetic is written here because no installed library reads Live Link's sub-frame timecodes.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from ..errors import ExportError, InputFileError
from ..io.motion import MotionFile, as_motion_file
from ..rigs.arkit import ARKIT_BLENDSHAPES, arkit_key, arkit_sources
from .clip import AnimationTarget, Clip

__all__ = ["LIVELINK_BLENDSHAPE_COLUMNS", "LIVELINK_ROTATION_COLUMNS", "TIMECODE_RATES",
           "read_livelink_csv", "write_livelink_csv"]

#: The 52 blend-shape columns in the order Live Link Face writes them.
LIVELINK_BLENDSHAPE_COLUMNS: tuple[str, ...] = (
    "EyeBlinkLeft", "EyeLookDownLeft", "EyeLookInLeft", "EyeLookOutLeft", "EyeLookUpLeft",
    "EyeSquintLeft", "EyeWideLeft", "EyeBlinkRight", "EyeLookDownRight", "EyeLookInRight",
    "EyeLookOutRight", "EyeLookUpRight", "EyeSquintRight", "EyeWideRight",
    "JawForward", "JawRight", "JawLeft", "JawOpen", "MouthClose", "MouthFunnel", "MouthPucker",
    "MouthRight", "MouthLeft", "MouthSmileLeft", "MouthSmileRight", "MouthFrownLeft",
    "MouthFrownRight", "MouthDimpleLeft", "MouthDimpleRight", "MouthStretchLeft",
    "MouthStretchRight", "MouthRollLower", "MouthRollUpper", "MouthShrugLower", "MouthShrugUpper",
    "MouthPressLeft", "MouthPressRight", "MouthLowerDownLeft", "MouthLowerDownRight",
    "MouthUpperUpLeft", "MouthUpperUpRight", "BrowDownLeft", "BrowDownRight", "BrowInnerUp",
    "BrowOuterUpLeft", "BrowOuterUpRight", "CheekPuff", "CheekSquintLeft", "CheekSquintRight",
    "NoseSneerLeft", "NoseSneerRight", "TongueOut",
)
#: The rotation columns recordings carry after the blend shapes.
LIVELINK_ROTATION_COLUMNS: tuple[str, ...] = (
    "HeadYaw", "HeadPitch", "HeadRoll", "LeftEyeYaw", "LeftEyePitch", "LeftEyeRoll",
    "RightEyeYaw", "RightEyePitch", "RightEyeRoll",
)
#: Standard timecode rates, the candidates for the rate of the ``FF`` field.
TIMECODE_RATES: tuple[int, ...] = (24, 25, 30, 48, 50, 60, 100, 120)
#: Live Link Face's default capture rate: assumed for a take within one second of timecode.
DEFAULT_RATE = 60

_TIMECODE = re.compile(r"^(\d{1,3}):(\d{2}):(\d{2})[:;](\d{1,3}(?:\.\d*)?)$")
_LAYOUT = "Timecode,BlendShapeCount,EyeBlinkLeft,…"
_ARKIT_BY_KEY = {name.lower(): name for name in ARKIT_BLENDSHAPES}
_ROTATION_KEYS = {name.lower() for name in LIVELINK_ROTATION_COLUMNS}


def _header(path: Path, line: int, names: list[str]) -> tuple[int, dict[str, int], list[str], list[str]]:
    """(first value column, ARKit name -> column, ignored rotation columns, unknown columns)."""
    if not names or names[0].lower() != "timecode":
        raise InputFileError(f"{path} line {line}: the first column is {(names or [''])[0]!r}, not 'Timecode'; "
                             f"a Live Link Face CSV starts with the header {_LAYOUT}")
    first = 2 if len(names) > 1 and names[1].lower() == "blendshapecount" else 1
    arkit, rotations, unknown, seen = {}, [], [], set()
    for column, name in enumerate(names[first:], start=first):
        if not name:
            continue
        if name.lower() in seen:
            raise InputFileError(f"{path} line {line}: column {name!r} appears twice; keep one of them")
        seen.add(name.lower())
        shape = _ARKIT_BY_KEY.get(name.lower())
        if shape is not None and arkit_key(name) == shape:
            arkit[shape] = column
        elif name.lower() in _ROTATION_KEYS:
            rotations.append(name)
        else:
            unknown.append(name)
    if not arkit:
        raise InputFileError(f"{path} line {line}: no ARKit blend-shape column (EyeBlinkLeft, JawOpen, …) "
                             f"in the header; a Live Link Face CSV has the header {_LAYOUT}")
    return first, arkit, rotations, unknown


def _timecode(path: Path, line: int, text: str) -> tuple[int, float]:
    """(whole seconds, frame field with its fraction) of ``HH:MM:SS:FF.fff``."""
    match = _TIMECODE.match(text)
    if match is None:
        raise InputFileError(f"{path} line {line}: timecode {text!r} is not HH:MM:SS:FF.fff "
                             f"(e.g. 18:20:31:52.128); fix or delete the line")
    hours, minutes, seconds, frame = match.groups()
    if int(minutes) > 59 or int(seconds) > 59:
        raise InputFileError(f"{path} line {line}: timecode {text!r} has minutes or seconds above 59; "
                             f"fix or delete the line")
    return 3600 * int(hours) + 60 * int(minutes) + int(seconds), float(frame)


def _timecode_rate(path: Path, lines: list[int], seconds: np.ndarray, frames: np.ndarray,
                   given: float | None) -> float:
    """R, the rate the frame field counts at (see the module doc)."""
    top = int(np.argmax(frames))
    if given is not None:
        if not (given > 0 and math.isfinite(given)):
            raise InputFileError(f"{path}: timecode_rate={given} is not a positive frame rate; give the "
                                 f"capture's rate, e.g. timecode_rate=60")
        if frames[top] >= given:
            raise InputFileError(f"{path} line {lines[top]}: frame field {frames[top]:g} is not below "
                                 f"timecode_rate={given:g}; give the rate the timecode counts frames at")
        return float(given)
    if np.all(seconds == seconds[0]):  # FF never wraps: any rate above the largest FF fits; assume 60
        return float(next((r for r in TIMECODE_RATES if r >= DEFAULT_RATE and frames[top] < r), TIMECODE_RATES[-1]))
    for rate in TIMECODE_RATES:
        if frames[top] < rate:
            _warn_if_one_row_sets(path, lines, frames, rate)
            return float(rate)
    raise InputFileError(f"{path} line {lines[top]}: frame field {frames[top]:g} is not below any standard "
                         f"timecode rate ({', '.join(map(str, TIMECODE_RATES))}); give the rate "
                         f"explicitly (timecode_rate=...)")


def _warn_if_one_row_sets(path: Path, lines: list[int], frames: np.ndarray, rate: int) -> None:
    """Say so (one line) when a single row's frame field alone raises the timecode rate read from the file.

    A damaged ``FF`` (a 30 fps take with one ``…:45.000``) would otherwise read the whole take at
    another rate (48), with every frame's time and the clip's rate changed and nothing said.
    """
    lower = [r for r in TIMECODE_RATES if r < rate]
    if not lower or len(frames) < 3:
        return
    above = np.nonzero(frames >= lower[-1])[0]
    if len(above) != 1:
        return
    row = int(above[0])
    others = float(np.delete(frames, row).max())
    fits = next(r for r in TIMECODE_RATES if others < r)
    if fits == rate:
        return
    import warnings

    warnings.warn(f"{path} line {lines[row]}: its frame field {frames[row]:g} alone sets the timecode rate to "
                  f"{rate} (every other row fits {fits}), so the take is read at that rate; fix or delete the "
                  f"line if it is damaged", stacklevel=4)


def _values(path: Path, rows: list[tuple[int, list[str]]], columns: list[int], names: list[str]) -> np.ndarray:
    values = np.empty((len(rows), len(columns)), dtype=np.float64)
    for r, (line, fields) in enumerate(rows):
        for c, column in enumerate(columns):
            try:
                value = float(fields[column])
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise InputFileError(f"{path} line {line}, column {names[column]}: {fields[column]!r} is "
                                     f"not a finite number; fix or delete the line")
            values[r, c] = value
    return values


def _frame_numbers(times: np.ndarray) -> tuple[np.ndarray, float]:
    """(frame number of each row [R] int64, the clip's fps) from row times [R] in seconds.

    Rows are one frame apart at the median interval; each row's frame is the previous row's plus
    its interval in such frames, rounded (so sub-frame jitter below half a frame and a slightly
    wrong median never drift), and the rate is the least-squares slope of frame number over time,
    rounded to an integer when within 1 %.
    """
    if len(times) < 2:
        return np.zeros(len(times), dtype=np.int64), 0.0
    intervals = np.diff(times)
    step = float(np.median(intervals))
    numbers = np.concatenate([[0], np.cumsum(np.rint(intervals / step))]).astype(np.int64)
    fps = 1.0 / step if numbers[-1] == 0 else float(np.polyfit(times - times[0], numbers, 1)[0])
    fps = float(round(fps)) if abs(fps - round(fps)) <= 0.01 * fps else round(fps, 3)
    return numbers, fps


def _on_frames(numbers: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Rows [R, C] at frame ``numbers`` -> frames [T, C] (module doc); (frames, filled, replaced)."""
    frames = np.full((int(numbers[-1]) + 1, values.shape[1]), np.nan)
    frames[numbers] = values  # a later row on the same frame wins (numpy assigns in order)
    replaced = len(numbers) - len(np.unique(numbers))
    empty = np.isnan(frames[:, 0])
    if empty.any():
        known = np.nonzero(~empty)[0]
        for c in range(values.shape[1]):
            frames[empty, c] = np.interp(np.nonzero(empty)[0], known, frames[known, c])
    return frames, int(empty.sum()), replaced


def read_livelink_csv(source: Path | MotionFile, target: AnimationTarget, *, timecode_rate: float | None = None
                      ) -> Clip:
    """A Live Link Face CSV -> a clip of ``target``'s expression weights (module doc for the rules).

    Args:
        source: the CSV file, or the :class:`~morph.io.motion.MotionFile` read from it (its rows).
        target: the asset; its ``expression_names`` are what the capture can drive.
        timecode_rate: the rate the timecode's frame field counts at (Live Link Face: its
            capture rate, e.g. 60); ``None`` reads it from the file. (Resampling the clip to
            another rate is ``morph animate --fps``'s business, not the reader's.)

    Returns:
        ``Clip`` with ``expression_names`` (the driven targets, in the target's order) and
        ``expression_weights`` [T, E] float64 in [0, 1]; no joints.
    """
    motion = as_motion_file(source, "livelink")
    path, rows = motion.path, list(motion.content)
    if not rows:
        raise InputFileError(f"{path}: the file is empty; a Live Link Face CSV starts with the header {_LAYOUT}")
    (header_line, names), rows = rows[0], rows[1:]
    while names and not names[-1]:  # a trailing comma on every line
        names = names[:-1]
    first, arkit, rotations, unknown = _header(path, header_line, names)
    if not rows:
        raise InputFileError(f"{path}: a header but no frames; record a take with Live Link Face and "
                             f"export it again")
    for line, fields in rows:
        if len(fields) < len(names) or any(fields[len(names):]):
            raise InputFileError(f"{path} line {line}: {len(fields)} fields, the header has {len(names)} "
                                 f"columns; the file is cut or damaged: export it again or delete the line")

    drives: dict[str, list[str]] = {}  # target expression -> the ARKit columns driving it (one)
    missing = []
    for shape in arkit:
        sources = arkit_sources(shape, target.expression_names)
        if not sources:
            missing.append(shape)
        for source in sources:
            drives.setdefault(source, []).append(shape)
    if not drives:
        have = ", ".join(target.expression_names[:6]) + (", …" if len(target.expression_names) > 6 else "")
        raise InputFileError(f"{path} holds nothing this asset has: none of its {len(arkit)} ARKit columns names "
                             f"one of its expressions ({'they are ' + have if have else 'it has none'}); face "
                             f"captures drive assets with ARKit- or ICT-named expressions (ictface, body)")

    lines = [line for line, _ in rows]
    stamps = [_timecode(path, line, fields[0]) for line, fields in rows]
    seconds = np.array([s for s, _ in stamps], dtype=np.int64)
    frame_field = np.array([f for _, f in stamps], dtype=np.float64)
    shapes = list(arkit)
    values = _values(path, rows, [arkit[s] for s in shapes], names)
    rate = _timecode_rate(path, lines, seconds, frame_field, timecode_rate)
    how = "given" if timecode_rate is not None else "assumed: the take stays within one second" \
        if np.all(seconds == seconds[0]) else "from the frame field"
    times = (seconds - seconds[0]) + frame_field / rate
    intervals = np.diff(times)
    backwards = np.nonzero(intervals <= 0)[0]
    if backwards.size:
        r = int(backwards[0]) + 1
        raise InputFileError(f"{path} line {lines[r]}: timecode {rows[r][1][0]} is not after line "
                             f"{lines[r - 1]}'s {rows[r - 1][1][0]}; rows must be in recording order "
                             f"(sort them by Timecode, drop repeats)")
    numbers, clip_fps = _frame_numbers(times)
    clip_fps = clip_fps or rate

    weights, filled, replaced = _on_frames(numbers, values)
    clipped = int(((weights < 0) | (weights > 1)).sum())
    weights = np.clip(weights, 0.0, 1.0)

    driven = [name for name in target.expression_names if name in drives]
    column_of = {shape: c for c, shape in enumerate(shapes)}
    expression_weights = np.stack([weights[:, column_of[drives[name][0]]] for name in driven], axis=1)

    notes = [f"{path.name}: Live Link Face CSV, {len(rows)} rows -> {len(weights)} frames at {clip_fps:g} fps "
             f"(timecode rate {rate:g}, {how}); drives {len(driven)} expressions "
             f"from {len(arkit) - len(missing)} ARKit columns"]
    if missing:
        notes.append(f"not on this asset: {', '.join(missing)}")
    absent = [shape for shape in ARKIT_BLENDSHAPES if shape not in arkit]
    if absent:
        notes.append(f"not in the file: {', '.join(absent)}")
    if rotations:
        notes.append(f"head/eye rotation columns ignored ({', '.join(rotations)}): the clip drives "
                     f"blend shapes only")
    if unknown:
        notes.append(f"unknown columns ignored: {', '.join(unknown)}")
    if filled:
        notes.append(f"{filled} dropped frames filled by linear interpolation")
    if replaced:
        notes.append(f"{replaced} rows on an already-filled frame replaced it")
    if clipped:
        notes.append(f"{clipped} values clipped to [0, 1]")
    return Clip(fps=clip_fps, expression_names=tuple(driven), expression_weights=expression_weights,
                source="; ".join(notes))


def _timecode_text(frame: int, fps: float, rate: int) -> str:
    """Frame ``frame`` of a clip at ``fps`` as ``HH:MM:SS:FF.fff`` with the frame field at ``rate``."""
    position = round(frame * rate / fps, 3)  # in timecode frames
    whole = math.floor(position)
    seconds, field = divmod(whole, rate)
    hours, rest = divmod(seconds, 3600)
    minutes, seconds = divmod(rest, 60)
    return f"{hours:02d}:{minutes:02d}:{seconds:02d}:{field:02d}.{round((position - whole) * 1000):03d}"


def write_livelink_csv(clip: Clip, path: Path) -> Path:
    """Write ``clip``'s expression weights as a Live Link Face CSV (written atomically).

    Columns: ``Timecode``, ``BlendShapeCount`` (61), the 52 shapes in Live Link Face's order,
    then the 9 rotation columns as 0 (the clip carries no head motion). An ARKit shape takes the
    clip's weight under its ARKit name, else under its ICT FaceKit name (a split shape: the mean
    of its halves); shapes the clip lacks are 0. Timecodes start at 00:00:00:00 with the frame
    field at the smallest standard rate ≥ ``clip.fps`` (= ``clip.fps`` for 24, 25, 30, 48, 50,
    60, 100, 120; otherwise with sub-frame fractions).
    """
    from ..atomic import write_text

    rate = next((r for r in TIMECODE_RATES if r >= clip.fps - 1e-9), None)
    if rate is None:
        raise ExportError(f"clip at {clip.fps:g} fps: Live Link Face timecodes run at "
                         f"{', '.join(map(str, TIMECODE_RATES))} fps at most; resample the clip")
    weights = np.asarray(clip.expression_weights, dtype=np.float64)
    index = {name: e for e, name in enumerate(clip.expression_names)}
    columns = []
    for column in LIVELINK_BLENDSHAPE_COLUMNS:
        sources = arkit_sources(arkit_key(column), clip.expression_names)
        columns.append(weights[:, [index[s] for s in sources]].mean(axis=1) if sources
                       else np.zeros(clip.num_frames))
    header = ["Timecode", "BlendShapeCount", *LIVELINK_BLENDSHAPE_COLUMNS, *LIVELINK_ROTATION_COLUMNS]
    count = len(LIVELINK_BLENDSHAPE_COLUMNS) + len(LIVELINK_ROTATION_COLUMNS)
    lines = [",".join(header)]
    zeros = ",".join(["0"] * len(LIVELINK_ROTATION_COLUMNS))
    for t in range(clip.num_frames):
        values = ",".join(f"{float(column[t]):.6g}" for column in columns)
        lines.append(f"{_timecode_text(t, clip.fps, rate)},{count},{values},{zeros}")
    return write_text(path, "\n".join(lines) + "\n")
