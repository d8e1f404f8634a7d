"""One writer per output folder: a second command is refused at once; run.json records every file.

The claim (``morph.owned_folder.claim_folder``) is held by another process in most tests here
(spawned, so its ``flock`` is a real second holder); the commands run through the console
script's ``main`` as a user's would. ``test_two_runs_started_together`` starts two real
``morph run`` processes into one folder within a second.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from morph.owned_folder import LOCK_NAME, claim_folder
from morph.run.folder import is_complete, load_run
from tests.cli.helpers import folder_hash, morph, one_line
from tests.cli.test_resume import TINY

_IN_USE = (r"^error: output folder {folder} is in use: {command} \(pid (\d+) on {host}, since "
           r"\d{{4}}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00\) is writing to it; wait for it to finish, or choose another "
           r"output folder \(-o\)$")


@pytest.fixture(autouse=True)
def _with_tiny_plugins(tiny_plugins):
    yield


def _hold(folder, command, ready, release):
    with claim_folder(folder, command):
        ready.set()
        release.wait(60)


@pytest.fixture
def holder():
    """``hold(folder, command)``: another process claims ``folder`` until the test ends; returns its pid."""
    context = multiprocessing.get_context("spawn")
    started = []

    def hold(folder: Path, command: str = "morph run") -> int:
        ready, release = context.Event(), context.Event()
        process = context.Process(target=_hold, args=(str(folder), command, ready, release))
        process.start()
        started.append((process, release))
        assert ready.wait(60)
        return process.pid

    yield hold
    for process, release in started:
        release.set()
        process.join(30)


def _in_use(folder: Path, command: str = "morph run") -> re.Pattern:
    return re.compile(_IN_USE.format(folder=re.escape(str(folder)), command=re.escape(command),
                                     host=re.escape(socket.gethostname())))


def test_a_second_run_into_a_held_folder_is_refused_at_once(monkeypatch, capsys, tmp_path, holder):
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    pid = holder(folder)
    before = folder_hash(folder)
    began = time.perf_counter()
    assert morph(monkeypatch, "run", *TINY, "-o", folder) == 1
    elapsed = time.perf_counter() - began
    err = one_line(capsys.readouterr().err)
    match = _in_use(folder).match(err)
    assert match, err
    assert int(match.group(1)) == pid
    assert elapsed < 5 and "prompt sent" not in err  # before any model loads
    assert folder_hash(folder) == before


@pytest.mark.slow
@pytest.mark.parametrize("command", [["edit", "{run}", "--set", "pc1=0.5", "-o", "{out}"],
                                     ["swap-texture", "{run}", "{run}", "-o", "{out}"],
                                     ["render", "{out}"]])
def test_edit_swap_and_render_are_refused_on_a_held_folder(monkeypatch, capsys, tmp_path, holder, command):
    run = tmp_path / "finished"
    assert morph(monkeypatch, "run", *TINY, "-o", run) == 0
    out = tmp_path / "out"
    if command[0] == "render":
        assert morph(monkeypatch, "edit", run, "--set", "pc1=0.5", "-o", out) == 0
    else:
        out.mkdir()
    capsys.readouterr()
    holder(out, "morph batch")
    before = folder_hash(out)
    args = [part.format(run=run, out=out) for part in command]
    assert morph(monkeypatch, *args) == 1
    err = one_line(capsys.readouterr().err)
    assert _in_use(out, "morph batch").match(err), err
    assert folder_hash(out) == before


def test_a_stale_lock_is_taken_over_with_a_notice(monkeypatch, capsys, tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = {"command": "morph run", "pid": int(dead.stdout), "host": socket.gethostname(),
             "since": "2026-01-02T03:04:05+00:00"}
    (folder / LOCK_NAME).write_text(json.dumps(stale) + "\n")  # a killed holder leaves its file, not its lock
    assert morph(monkeypatch, "run", *TINY, "-o", folder) == 0
    err = one_line(capsys.readouterr().err)
    assert (f"notice: taking over the lock of {folder} left by morph run (pid {stale['pid']} on "
            f"{socket.gethostname()}, since 2026-01-02T03:04:05+00:00), which is no longer running") in err
    assert is_complete(folder) and not (folder / LOCK_NAME).exists()


def test_claims_nest_in_one_process_and_a_failed_claim_leaves_no_folder(tmp_path):
    folder = tmp_path / "a" / "b"
    with claim_folder(folder, "morph run") as outer:
        assert outer.created and not outer.occupied() and (folder / LOCK_NAME).is_file()
        with claim_folder(folder, "morph run") as inner:  # e.g. replace_folder inside export-clip's claim
            assert inner.created and not inner.existed()
        assert (folder / LOCK_NAME).is_file()  # the inner claim did not release it
    assert not (tmp_path / "a").exists()  # created by the claim, still empty: removed


def test_a_folder_holding_only_a_dead_commands_lock_counts_as_new(monkeypatch, tmp_path):
    from morph.owned_folder import FolderKind, replace_folder

    kind = FolderKind("test", ("a.txt",))
    left = tmp_path / "left"
    left.mkdir()
    (left / LOCK_NAME).write_text(json.dumps({"command": "morph edit", "pid": 0, "host": "elsewhere"}))
    notices = []
    import morph.owned_folder as owned

    monkeypatch.setattr(owned, "_notice", notices.append)
    with replace_folder(left, kind) as tmp:  # no --overwrite needed: nothing of the user's is there
        (tmp / "a.txt").write_text("new")
    assert (left / "a.txt").read_text() == "new" and not (left / LOCK_NAME).exists()
    assert notices and "left by morph edit (pid 0 on elsewhere" in notices[0]
    (tmp_path / "empty").mkdir()  # an existing folder, even empty, still needs --overwrite
    with pytest.raises(Exception, match="exists; pass --overwrite"):
        with replace_folder(tmp_path / "empty", kind):
            pass


def test_without_flock_the_recorded_pid_decides(monkeypatch, tmp_path):
    import errno
    import fcntl

    from morph.errors import FolderInUseError

    def no_flock(fd, operation):  # a network mount without locks
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(fcntl, "flock", no_flock)
    folder = tmp_path / "run"
    folder.mkdir()
    live = {"command": "morph batch", "pid": os.getppid(), "host": socket.gethostname(),
            "since": "2026-01-01T00:00:00+00:00"}
    (folder / LOCK_NAME).write_text(json.dumps(live))
    with pytest.raises(FolderInUseError, match=re.escape(f"morph batch (pid {os.getppid()} on ")):
        with claim_folder(folder, "morph run"):
            pass
    assert json.loads((folder / LOCK_NAME).read_text()) == live  # the holder's file is left alone
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    (folder / LOCK_NAME).write_text(json.dumps(dict(live, pid=int(dead.stdout))))
    notices = []
    with claim_folder(folder, "morph run", notice=notices.append):
        assert json.loads((folder / LOCK_NAME).read_text())["pid"] == os.getpid()
    assert len(notices) == 1 and f"pid {int(dead.stdout)}" in notices[0]
    assert not (folder / LOCK_NAME).exists()


def test_run_json_records_every_file_and_a_changed_log_is_noticed(monkeypatch, tmp_path):
    folder = tmp_path / "run"
    assert morph(monkeypatch, "run", *TINY, "run.preview_every=1", "-o", folder) == 0
    files = json.loads((folder / "run.json").read_text())["files"]
    on_disk = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*")
                     if p.is_file() and p.name not in ("run.json", ".morph-folder"))
    assert sorted(files) == on_disk and "log.jsonl" in files and any(f.startswith("preview/") for f in files)
    assert is_complete(folder)
    with open(folder / "log.jsonl", "a") as log:  # what a second writer's steps did before the lock
        log.write('{"step": 0}\n')
    assert not is_complete(folder)
    with pytest.raises(Exception, match=r"log.jsonl has changed size since the run finished"):
        load_run(folder)


def test_a_kept_checkpoint_is_recorded_and_an_old_record_without_the_log_still_reads(monkeypatch, tmp_path):
    folder = tmp_path / "run"
    assert morph(monkeypatch, "run", *TINY, "run.keep_checkpoint=true", "-o", folder) == 0
    manifest = json.loads((folder / "run.json").read_text())
    assert "checkpoint.pt" in manifest["files"] and "log.jsonl" in manifest["files"]
    for name in ("log.jsonl", "checkpoint.pt"):  # as morph 0.x wrote it: neither file listed
        del manifest["files"][name]
    (folder / "run.json").write_text(json.dumps(manifest))
    assert is_complete(folder) and load_run(folder).num_coefficients > 0


#: installed plugins only (a subprocess has no test registrations): the example capsule, the tiny SD1.5
_SUBPROCESS_RUN = ["geometry.name=example", "geometry.rings=4", "geometry.segments=6", "renderer.name=torch",
                   "diffusion.name=sd15", "schedule.low_resolution=16", "schedule.high_resolution=32",
                   "schedule.low_resolution_steps=1", "camera.num_views=1", "appearance.levels=2",
                   "appearance.log2_table_size=8", "run.texture_resolution=16", "run.turntable_resolution=32",
                   "run.preview_every=0", "run.checkpoint_every=50", "run.device=cpu", "sds.negative_prompt="]
_STEPS = 150


@pytest.fixture(scope="module")
def tiny_sd15(tmp_path_factory) -> Path:
    from morph_diffusion.tiny import write_tiny_models

    return write_tiny_models(tmp_path_factory.mktemp("one-writer") / "tiny").sd15


@pytest.mark.slow
def test_two_runs_started_together_one_is_refused_the_other_is_intact(tmp_path, tiny_sd15):
    folder = tmp_path / "run"
    env = dict(os.environ, HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1")
    processes = {}
    for prompt in ("a house", "a tower"):
        processes[prompt] = subprocess.Popen(
            [sys.executable, "-m", "morph_cli", "run", "-p", prompt, "-o", str(folder), "-n", str(_STEPS),
             f"diffusion.model={tiny_sd15}", *_SUBPROCESS_RUN],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        time.sleep(0.5)  # two users pressing Enter within a second
    results = {prompt: (p.wait(300), p.stderr.read()) for prompt, p in processes.items()}
    codes = sorted(code for code, _ in results.values())
    assert codes == [0, 1], results
    winner = next(prompt for prompt, (code, _) in results.items() if code == 0)
    refused = one_line(next(err for code, err in results.values() if code == 1))
    assert _in_use(folder).match(refused[refused.find("error:"):]), refused
    assert "prompt sent" not in refused and "steps" not in refused  # refused before its models loaded
    assert is_complete(folder)
    steps = [json.loads(line)["step"] for line in (folder / "log.jsonl").read_text().splitlines()]
    assert steps == list(range(_STEPS))  # one run's steps, once each
    manifest = json.loads((folder / "run.json").read_text())
    assert manifest["provenance"]["prompt_sent"].startswith(winner)
    assert load_run(folder).config.run.prompt == winner
    assert not (folder / LOCK_NAME).exists()
