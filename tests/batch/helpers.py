"""Helpers of the batch tests: tiny run settings, the kill hook's source, folder checks."""

from __future__ import annotations

import json
import os
from pathlib import Path

from morph.batch.index import BatchIndex
from morph.batch.runfolder import is_complete
from morph.testing.tiny_prior import TINY_EXAMPLE_RUN

KILL_MARKER_ENV = "MORPH_TEST_KILL_MARKER"

TINY_OVERRIDES = list(TINY_EXAMPLE_RUN)

KILL_HOOK = f'''"""Test hook: SIGKILL this process at step 1 of a run, once (armed by a marker file)."""
import os
import signal

from morph.hooks import hookimpl


@hookimpl
def morph_on_step(step, record):
    marker = os.environ.get("{KILL_MARKER_ENV}")
    if not marker or step != 1:
        return
    try:
        os.unlink(marker)  # the claim: only one process can delete it
    except FileNotFoundError:
        return
    os.kill(os.getpid(), signal.SIGKILL)
'''


def write_prompts(path: Path, prompts: list[str]) -> Path:
    path.write_text("\n".join(prompts) + "\n")
    return path


def index_records(out_dir: Path) -> list[dict]:
    return BatchIndex(out_dir / "index.jsonl").records()


def assert_every_row_complete_once(out_dir: Path, names: list[str]) -> None:
    """Exactly the rows' folders exist, each complete, nothing half-written left anywhere."""
    folders = sorted(p.name for p in out_dir.iterdir() if p.is_dir())
    assert folders == sorted(names)
    for name in names:
        folder = out_dir / name
        assert is_complete(folder), f"{name} is not complete"
        for required in ("mesh.obj", "mesh.glb", "coefficients.json", "turntable.png", "config.yaml"):
            assert (folder / required).is_file(), f"{name} lacks {required}"
        assert json.loads((folder / "run.json").read_text())["status"] == "complete"
        assert not (folder / "checkpoint.pt").exists()
    leftovers = [str(p) for p in out_dir.rglob(".tmp-*")]
    assert leftovers == []
    latest = BatchIndex(out_dir / "index.jsonl").latest()
    assert sorted(r["name"] for r in latest.values()) == sorted(names)
    assert {r["status"] for r in latest.values()} == {"complete"}


def coefficients(folder: Path) -> dict:
    return json.loads((folder / "coefficients.json").read_text())["coefficients"]


def environment_with(**variables: str) -> dict:
    env = dict(os.environ)
    env.update(variables)
    return env
