"""index.jsonl survives a torn last line; one driver per OUT_DIR."""

from __future__ import annotations

import json
import multiprocessing

import pytest

from morph.batch.index import BatchIndex, IndexRecord
from morph.batch.lock import batch_lock
from morph.errors import OutputExistsError


def test_last_record_per_row_is_its_state(tmp_path):
    index = BatchIndex(tmp_path / "index.jsonl")
    index.append(IndexRecord(0, "0000-a", "a", "failed", "/o/0000-a", attempt=1, error="boom"))
    index.append(IndexRecord(1, "0001-b", "b", "complete", "/o/0001-b"))
    index.append(IndexRecord(0, "0000-a", "a", "complete", "/o/0000-a", attempt=2))
    assert len(index.records()) == 3
    assert {row: r["status"] for row, r in index.latest().items()} == {0: "complete", 1: "complete"}
    assert index.latest()[0]["attempt"] == 2


def test_a_torn_line_is_skipped_and_the_next_append_starts_fresh(tmp_path):
    path = tmp_path / "index.jsonl"
    index = BatchIndex(path)
    index.append(IndexRecord(0, "0000-a", "a", "complete", "/o/0000-a"))
    with open(path, "a") as handle:  # a driver killed in the middle of a write
        handle.write('{"row": 1, "name": "0001-b", "sta')
    index.append(IndexRecord(1, "0001-b", "b", "complete", "/o/0001-b"))
    assert [r["row"] for r in index.records()] == [0, 1]
    lines = path.read_text().splitlines()
    assert len(lines) == 3 and json.loads(lines[2])["row"] == 1


def _hold_lock(folder, ready, release):
    with batch_lock(folder):
        ready.set()
        release.wait(10)


def test_a_second_driver_on_the_same_folder_is_refused_until_the_first_ends(tmp_path):
    context = multiprocessing.get_context("spawn")
    ready, release = context.Event(), context.Event()
    holder = context.Process(target=_hold_lock, args=(tmp_path, ready, release))
    holder.start()
    try:
        assert ready.wait(30)
        with pytest.raises(OutputExistsError, match=r"^output folder .* is in use: morph batch \(pid \d+ on .*, since .*\) is writing to it; "
                                                      r"wait for it to finish, or choose another output folder \(-o\)$"):
            with batch_lock(tmp_path):
                pass
    finally:
        release.set()
        holder.join(30)
    with batch_lock(tmp_path):  # released when the holder ended
        pass


def test_a_killed_driver_leaves_no_lock_behind(tmp_path):
    context = multiprocessing.get_context("spawn")
    ready, release = context.Event(), context.Event()
    holder = context.Process(target=_hold_lock, args=(tmp_path, ready, release))
    holder.start()
    assert ready.wait(30)
    holder.kill()
    holder.join(30)
    with batch_lock(tmp_path):
        pass
