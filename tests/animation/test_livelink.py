"""Live Link Face CSV: columns to an asset's expressions (ARKit- or ICT-named), frame rate from the
timecode, dropped frames, clipping, one-line errors, and the writer's round trip. CSVs are written here."""

from __future__ import annotations

import numpy as np
import pytest

from morph.animation import AnimationTarget, Clip
from morph.rigs.arkit import ARKIT_BLENDSHAPES, ICT_ORDER
from morph.animation.livelink import (LIVELINK_BLENDSHAPE_COLUMNS, LIVELINK_ROTATION_COLUMNS,
                                      read_livelink_csv, write_livelink_csv)
from morph.animation.readers import read_motion
from morph.errors import InputFileError

HEADER = ["Timecode", "BlendShapeCount", *LIVELINK_BLENDSHAPE_COLUMNS, *LIVELINK_ROTATION_COLUMNS]
ARKIT_TARGET = AnimationTarget((), (), np.zeros((0, 3)), expression_names=tuple(sorted(ARKIT_BLENDSHAPES)))
ICT_TARGET = AnimationTarget((), (), np.zeros((0, 3)), expression_names=ICT_ORDER)
ICTFACE_ARKIT = tuple(n for n in ARKIT_BLENDSHAPES if n != "tongueOut") + ICT_ORDER[-4:]


def _timecode(seconds: int, frame: float) -> str:
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h:02d}:{m:02d}:{s:02d}:{frame:06.3f}"


def _capture(frames: int = 90, rate: int = 60, step: int = 1, start=(66031, 30), seed: int = 0):
    """(rows of text, values [T, 61]) of a realistic take: sub-frame jitter, head columns in radians."""
    rng = np.random.default_rng(seed)
    values = np.round(rng.uniform(0, 1, (frames, 52)), 4)
    values[:, LIVELINK_BLENDSHAPE_COLUMNS.index("JawOpen")] = np.round(np.linspace(0, 1, frames), 4)
    heads = np.round(rng.uniform(-0.3, 0.3, (frames, 9)), 4)
    rows, (second, frame0) = [], start
    for t in range(frames):
        position = frame0 + t * step + rng.uniform(0.0, 0.4)  # Live Link's sub-frame part
        rows.append([_timecode(second + int(position // rate), position % rate), "61",
                     *[f"{v:g}" for v in values[t]], *[f"{v:g}" for v in heads[t]]])
    return rows, values


def _write(path, rows, header=HEADER, end="\n"):
    path.write_text("\n".join(",".join(row) for row in [header, *rows]) + end)
    return path


def _message(info) -> str:
    message = str(info.value)
    assert "\n" not in message
    return message


def test_a_realistic_take_drives_every_arkit_shape_at_60_fps(tmp_path):
    rows, values = _capture()
    clip = read_livelink_csv(_write(tmp_path / "take.csv", rows), ARKIT_TARGET)
    assert isinstance(clip, Clip) and clip.fps == 60 and clip.num_frames == 90 and clip.joint_names == ()
    assert clip.expression_names == ARKIT_TARGET.expression_names  # the target's order
    for column, name in enumerate(LIVELINK_BLENDSHAPE_COLUMNS):
        e = clip.expression_names.index(name[0].lower() + name[1:])
        assert np.allclose(clip.expression_weights[:, e], values[:, column], atol=1e-9), name
    assert clip.expression_weights[-1, clip.expression_names.index("jawOpen")] == 1.0
    assert "90 rows -> 90 frames at 60 fps (timecode rate 60, from the frame field)" in clip.source
    assert "head/eye rotation columns ignored (HeadYaw, HeadPitch, HeadRoll, LeftEyeYaw" in clip.source
    assert "not on this asset" not in clip.source and "dropped" not in clip.source


def test_an_ict_named_asset_is_driven_through_the_table(tmp_path):
    rows, values = _capture()
    clip = read_livelink_csv(_write(tmp_path / "take.csv", rows), ICT_TARGET)
    column = {name: c for c, name in enumerate(LIVELINK_BLENDSHAPE_COLUMNS)}
    weight = {name: clip.expression_weights[:, e] for e, name in enumerate(clip.expression_names)}
    assert np.allclose(weight["eyeBlink_L"], values[:, column["EyeBlinkLeft"]])
    assert np.allclose(weight["eyeBlink_R"], values[:, column["EyeBlinkRight"]])
    assert np.allclose(weight["jawOpen"], values[:, column["JawOpen"]])
    # browInnerUp = browInnerUp_L + browInnerUp_R: both halves take ARKit's weight
    assert np.allclose(weight["browInnerUp_L"], values[:, column["BrowInnerUp"]])
    assert np.allclose(weight["browInnerUp_R"], values[:, column["BrowInnerUp"]])
    assert np.allclose(weight["cheekPuff_R"], values[:, column["CheekPuff"]])
    assert len(clip.expression_names) == 53  # every listed ICT shape; the 4 ICT-only ones are not in a capture
    assert "drives 53 expressions from 51 ARKit columns; not on this asset: tongueOut" in clip.source


def test_the_ictface_arkit_asset_lacks_only_tongue_out(tmp_path):
    rows, _ = _capture()
    target = AnimationTarget((), (), np.zeros((0, 3)), expression_names=ICTFACE_ARKIT)
    clip = read_livelink_csv(_write(tmp_path / "take.csv", rows), target)
    assert clip.expression_names == ICTFACE_ARKIT[:51] and clip.expression_weights.shape == (90, 51)
    assert "not on this asset: tongueOut;" in clip.source


@pytest.mark.parametrize("rate", [24, 25, 30, 50, 60])
def test_the_frame_rate_comes_from_the_timecode(tmp_path, rate):
    rows, _ = _capture(frames=rate + 10, rate=rate, start=(100, rate - 5))
    clip = read_livelink_csv(_write(tmp_path / "take.csv", rows), ARKIT_TARGET)
    assert clip.fps == rate and clip.num_frames == rate + 10


def test_a_30_fps_capture_on_a_60_fps_timecode(tmp_path):
    rows, values = _capture(frames=40, rate=60, step=2, start=(100, 0))
    clip = read_livelink_csv(_write(tmp_path / "take.csv", rows), ARKIT_TARGET)
    assert clip.fps == 30 and clip.num_frames == 40
    assert "(timecode rate 60, from the frame field)" in clip.source


def test_dropped_frames_are_interpolated(tmp_path):
    rows, values = _capture(frames=80)
    kept = [row for t, row in enumerate(rows) if t not in (10, 11, 40)]
    clip = read_livelink_csv(_write(tmp_path / "take.csv", kept), ARKIT_TARGET)
    assert clip.num_frames == 80 and clip.fps == 60
    jaw = clip.expression_weights[:, clip.expression_names.index("jawOpen")]
    assert np.allclose(jaw, values[:, LIVELINK_BLENDSHAPE_COLUMNS.index("JawOpen")], atol=2e-4)  # a linear ramp
    blink = clip.expression_weights[:, clip.expression_names.index("eyeBlinkLeft")]
    column = values[:, LIVELINK_BLENDSHAPE_COLUMNS.index("EyeBlinkLeft")]
    assert np.isclose(blink[40], (column[39] + column[41]) / 2)
    assert np.allclose(np.delete(blink, [10, 11, 40]), np.delete(column, [10, 11, 40]))
    assert "3 dropped frames filled by linear interpolation" in clip.source


def test_a_short_take_assumes_60_fps_and_takes_an_override(tmp_path):
    rows, _ = _capture(frames=20, start=(100, 3))  # within one second: FF never wraps
    path = _write(tmp_path / "short.csv", rows)
    clip = read_livelink_csv(path, ARKIT_TARGET)
    assert clip.fps == 60 and "(timecode rate 60, assumed: the take stays within one second)" in clip.source
    clip = read_livelink_csv(path, ARKIT_TARGET, timecode_rate=30)
    assert clip.fps == 30 and clip.num_frames == 20 and "(timecode rate 30, given)" in clip.source
    with pytest.raises(InputFileError) as info:
        read_livelink_csv(path, ARKIT_TARGET, timecode_rate=20)
    assert _message(info) == (f"{path} line 21: frame field {float(rows[-1][0].split(':')[-1]):g} is not "
                              f"below timecode_rate=20; give the rate the timecode counts frames at")


def test_weights_are_clipped_to_the_unit_interval(tmp_path):
    rows, _ = _capture(frames=70)
    rows[5][2 + LIVELINK_BLENDSHAPE_COLUMNS.index("JawOpen")] = "1.25"
    rows[6][2 + LIVELINK_BLENDSHAPE_COLUMNS.index("EyeBlinkLeft")] = "-0.1"
    clip = read_livelink_csv(_write(tmp_path / "take.csv", rows), ARKIT_TARGET)
    assert clip.expression_weights.min() >= 0 and clip.expression_weights.max() <= 1
    assert clip.expression_weights[5, clip.expression_names.index("jawOpen")] == 1.0
    assert clip.expression_weights[6, clip.expression_names.index("eyeBlinkLeft")] == 0.0
    assert "2 values clipped to [0, 1]" in clip.source


def test_lenient_about_first_letter_bom_and_trailing_commas(tmp_path):
    rows, values = _capture(frames=70)
    header = ["Timecode", "BlendShapeCount"] + [n[0].lower() + n[1:] for n in LIVELINK_BLENDSHAPE_COLUMNS]
    header += list(LIVELINK_ROTATION_COLUMNS) + [""]
    path = tmp_path / "take.csv"
    path.write_text("\ufeff" + "\n".join(",".join(row) + "," for row in [header[:-1], *rows]) + "\n")
    clip = read_livelink_csv(path, ARKIT_TARGET)
    assert clip.num_frames == 70 and len(clip.expression_names) == 52


def test_a_partial_file_names_what_it_lacks(tmp_path):
    rows, _ = _capture(frames=70)
    keep = [0, 2 + LIVELINK_BLENDSHAPE_COLUMNS.index("JawOpen"), 2 + LIVELINK_BLENDSHAPE_COLUMNS.index("EyeBlinkLeft")]
    path = _write(tmp_path / "take.csv", [[row[k] for k in keep] + ["7"] for row in rows],
                  header=["Timecode", "JawOpen", "EyeBlinkLeft", "Confidence"])
    clip = read_livelink_csv(path, ARKIT_TARGET)
    assert clip.expression_names == ("eyeBlinkLeft", "jawOpen")
    assert "not in the file: eyeLookDownLeft" in clip.source and "unknown columns ignored: Confidence" in clip.source


def _error(tmp_path, text: str, target=ARKIT_TARGET) -> tuple[str, str]:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(InputFileError) as info:
        read_livelink_csv(path, target)
    return _message(info), str(path)


def test_malformed_files_are_one_line_errors_naming_the_line(tmp_path):
    good = ",".join(HEADER) + "\n"
    row = "00:00:01:00.000,61," + ",".join(["0.5"] * 61) + "\n"
    message, path = _error(tmp_path, "")
    assert message == f"{path}: the file is empty; a Live Link Face CSV starts with the header Timecode,BlendShapeCount,EyeBlinkLeft,…"
    message, path = _error(tmp_path, "Time,JawOpen\n1,0.5\n")
    assert message == f"{path} line 1: the first column is 'Time', not 'Timecode'; a Live Link Face CSV starts with the header Timecode,BlendShapeCount,EyeBlinkLeft,…"
    message, path = _error(tmp_path, "Timecode,BlendShapeCount,Foo\n")
    assert message == f"{path} line 1: no ARKit blend-shape column (EyeBlinkLeft, JawOpen, …) in the header; a Live Link Face CSV has the header Timecode,BlendShapeCount,EyeBlinkLeft,…"
    message, path = _error(tmp_path, "Timecode,JawOpen,JawOpen\n")
    assert message == f"{path} line 1: column 'JawOpen' appears twice; keep one of them"
    message, path = _error(tmp_path, good)
    assert message == f"{path}: a header but no frames; record a take with Live Link Face and export it again"
    message, path = _error(tmp_path, good + row + row[:40] + "\n")
    assert message == f"{path} line 3: 8 fields, the header has 63 columns; the file is cut or damaged: export it again or delete the line"
    message, path = _error(tmp_path, good + row + row.replace("00:00:01:00.000", "1:00:01"))
    assert message == f"{path} line 3: timecode '1:00:01' is not HH:MM:SS:FF.fff (e.g. 18:20:31:52.128); fix or delete the line"
    message, path = _error(tmp_path, good + row + row.replace(",0.5,", ",abc,", 1).replace(":00.000", ":01.000"))
    assert message == f"{path} line 3, column EyeBlinkLeft: 'abc' is not a finite number; fix or delete the line"
    message, path = _error(tmp_path, good + row.replace(":01:00", ":02:00") + row)
    assert message == f"{path} line 3: timecode 00:00:01:00.000 is not after line 2's 00:00:02:00.000; rows must be in recording order (sort them by Timecode, drop repeats)"
    message, path = _error(tmp_path, good + row + row.replace("00:00:01:00.000", "00:00:02:130.000"))
    assert message == f"{path} line 3: frame field 130 is not below any standard timecode rate (24, 25, 30, 48, 50, 60, 100, 120); give the rate explicitly (timecode_rate=...)"
    message, path = _error(tmp_path, good + row, AnimationTarget((), (), np.zeros((0, 3))))
    assert message == f"{path} holds nothing this asset has: none of its 52 ARKit columns names one of its expressions (it has none); face captures drive assets with ARKit- or ICT-named expressions (ictface, body)"
    other = AnimationTarget((), (), np.zeros((0, 3)), expression_names=("jawOpen", "roofUp"))
    message, path = _error(tmp_path, "Timecode,BlendShapeCount,EyeBlinkLeft\n00:00:00:00.000,1,0.5\n", other)
    assert message == f"{path} holds nothing this asset has: none of its 1 ARKit columns names one of its expressions (they are jawOpen, roofUp); face captures drive assets with ARKit- or ICT-named expressions (ictface, body)"


def test_round_trip_through_the_writer(tmp_path):
    rng = np.random.default_rng(3)
    clip = Clip(fps=60, expression_names=("jawOpen", "eyeBlinkLeft", "tongueOut"),
                expression_weights=np.round(rng.uniform(0, 1, (75, 3)), 5))
    path = write_livelink_csv(clip, tmp_path / "out.csv")
    lines = path.read_text().splitlines()
    assert lines[0].split(",") == HEADER and len(lines) == 76
    assert lines[1].startswith("00:00:00:00.000,61,") and lines[61].startswith("00:00:01:00.000,61,")
    back = read_livelink_csv(path, ARKIT_TARGET)
    assert back.fps == 60 and back.num_frames == 75
    for e, name in enumerate(clip.expression_names):
        assert np.allclose(back.expression_weights[:, back.expression_names.index(name)],
                           clip.expression_weights[:, e], atol=1e-6)
    others = [e for e, name in enumerate(back.expression_names) if name not in clip.expression_names]
    assert not back.expression_weights[:, others].any()  # shapes the clip lacks are written as 0


def test_round_trip_at_an_odd_rate_and_from_ict_names(tmp_path):
    weights = np.linspace(0, 1, 3 * 50).reshape(50, 3)
    clip = Clip(fps=37, expression_names=("browInnerUp_L", "browInnerUp_R", "eyeBlink_L"), expression_weights=weights)
    path = write_livelink_csv(clip, tmp_path / "out.csv")
    back = read_motion(path, ARKIT_TARGET)  # dispatched by the .csv suffix
    assert back.fps == 37 and back.num_frames == 50
    brow = back.expression_weights[:, back.expression_names.index("browInnerUp")]
    assert np.allclose(brow, weights[:, :2].mean(axis=1), atol=1e-6)  # the mean of ICT's halves
    assert np.allclose(back.expression_weights[:, back.expression_names.index("eyeBlinkLeft")], weights[:, 2], atol=1e-6)


def test_one_row_that_alone_sets_the_timecode_rate_is_named_in_one_warning(tmp_path):
    rows, _ = _capture(frames=50, rate=30, start=(100, 0))
    rows[-1][0] = _timecode(101, 45.0)  # a damaged frame field on the last row: 45 at a 30 fps take
    path = _write(tmp_path / "take.csv", rows)
    with pytest.warns(UserWarning) as caught:
        clip = read_livelink_csv(path, ARKIT_TARGET)
    assert [str(w.message) for w in caught] == [
        f"{path} line 51: its frame field 45 alone sets the timecode rate to 48 (every other row fits 30), so the "
        f"take is read at that rate; fix or delete the line if it is damaged"]
    assert clip.fps == 48  # what the warning says happened
    rows[-1][0] = _timecode(101, 19.2)  # the same take, undamaged: no warning, 30 fps
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert read_livelink_csv(_write(tmp_path / "good.csv", rows), ARKIT_TARGET).fps == 30
