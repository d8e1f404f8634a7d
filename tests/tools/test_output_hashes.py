"""tools/output_hashes.py: two records compare equal only when every output is, timings aside.

The comparison is checked on small hand-made records (each rule, and each way a difference must
fail); the slow test records the two real reference runs once and shows a one-byte change of a
texture fails the comparison.
"""

from __future__ import annotations

import importlib.util
import json
import os
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).parents[2]
_spec = importlib.util.spec_from_file_location("output_hashes", ROOT / "tools" / "output_hashes.py")
hashes = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = hashes
_spec.loader.exec_module(hashes)


def _record(folder: Path, seconds: float = 0.5, created: str = "2026-12-22T04:00:00", mesh: str = "v 0 0 0\n",
            field: torch.Tensor | None = None) -> Path:
    run = folder / "body"
    run.mkdir(parents=True)
    (run / "mesh.obj").write_text(mesh)
    (run / "log.jsonl").write_text("\n".join(json.dumps({"step": step, "loss": 1.0 / step, "seconds": seconds * step,
                                                         "render_ms": 3.0}) for step in (1, 2)) + "\n")
    torch.save({"table": torch.arange(6.0) if field is None else field}, run / "field.pt")
    log_hash = hashes.hashlib.sha256((run / "log.jsonl").read_bytes()).hexdigest()
    (run / "run.json").write_text(json.dumps({"created": created, "timings": {"total_seconds": seconds},
                                              "files": {"log.jsonl": log_hash, "mesh.obj": "abc"}}))
    (folder / "ictface").mkdir()
    (folder / hashes.HASHES).write_text("\n".join(hashes.sha256_lines(folder)) + "\n")
    return folder


def _verdicts(before: Path, after: Path) -> dict[str, bool]:
    return {name: equal for name, _, equal in hashes.compare(before, after)}


def test_runs_that_differ_only_in_wall_clock_time_are_the_same(tmp_path):
    before = _record(tmp_path / "a")
    after = _record(tmp_path / "b", seconds=0.7, created="2026-12-22T05:00:00")
    verdicts = _verdicts(before, after)
    assert verdicts == {"body/field.pt": True, "body/log.jsonl": True, "body/mesh.obj": True, "body/run.json": True}
    assert hashes.main(["compare", str(before), str(after)]) == 0


def test_a_changed_output_fails_and_is_named(tmp_path, capsys):
    before = _record(tmp_path / "a")
    after = _record(tmp_path / "b", mesh="v 0 0 1\n")
    assert _verdicts(before, after)["body/mesh.obj"] is False
    assert hashes.main(["compare", str(before), str(after)]) == 1
    assert "different: body/mesh.obj" in capsys.readouterr().out


def test_a_changed_loss_or_tensor_fails(tmp_path):
    before = _record(tmp_path / "a")
    changed_field = _record(tmp_path / "b", field=torch.arange(6.0) + 1e-6)
    assert _verdicts(before, changed_field)["body/field.pt"] is False
    changed_loss = _record(tmp_path / "c")
    log = changed_loss / "body/log.jsonl"
    log.write_text(log.read_text().replace('"loss": 0.5', '"loss": 0.25'))
    (changed_loss / hashes.HASHES).write_text("\n".join(hashes.sha256_lines(changed_loss)) + "\n")
    assert _verdicts(before, changed_loss)["body/log.jsonl"] is False


def test_a_file_in_one_record_only_fails(tmp_path):
    before = _record(tmp_path / "a")
    after = _record(tmp_path / "b")
    (after / "body/extra.png").write_bytes(b"png")
    (after / hashes.HASHES).write_text("\n".join(hashes.sha256_lines(after)) + "\n")
    assert _verdicts(before, after)["body/extra.png"] is False


def test_a_folder_without_hashes_is_refused(tmp_path):
    (tmp_path / "a").mkdir()
    with pytest.raises(SystemExit, match="has no sha256.txt"):
        hashes.compare(tmp_path / "a", tmp_path / "a")


@pytest.mark.slow  # two records of two tiny runs each, about two minutes on one core
def test_two_records_of_one_commit_compare_equal_and_a_changed_byte_fails(tmp_path):
    if not os.environ.get("MORPH_ICT_FACEKIT"):
        pytest.skip("the ictface run needs the ICT FaceKit: set MORPH_ICT_FACEKIT")
    before = tmp_path / "before"
    hashes.record(before)
    names = [line.split("  ", 1)[1] for line in (before / hashes.HASHES).read_text().splitlines()]
    for run in hashes.RUNS:
        for output in ("mesh.glb", "mesh.obj", "mesh.usdc", "config.yaml", "coefficients.json", "field.pt",
                       "log.jsonl", "run.json", "turntable.png", "textures/albedo.1001.png"):
            assert f"{run}/{output}" in names
    assert "ictface/textures/albedo.1004.png" in names  # the face prior's four UDIM tiles
    config = (before / "body/config.yaml").read_text()
    assert f"output: {hashes.SCRATCH / 'body'}" in config  # the fixed path that makes two records comparable

    after = tmp_path / "after"
    hashes.record(after)  # the same code again: equal but for wall-clock time, which compare leaves out
    assert hashes.main(["compare", str(before), str(after)]) == 0
    texture = after / "ictface/textures/albedo.1002.png"
    data = bytearray(texture.read_bytes())
    data[-20] ^= 1
    texture.write_bytes(bytes(data))
    (after / hashes.HASHES).write_text("\n".join(hashes.sha256_lines(after)) + "\n")
    assert hashes.main(["compare", str(before), str(before)]) == 0
    assert [name for name, _, equal in hashes.compare(before, after) if not equal] == [
        "ictface/textures/albedo.1002.png"]
