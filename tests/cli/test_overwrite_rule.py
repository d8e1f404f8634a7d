"""The overwrite rule, for every command that writes: a user's file or folder is never lost.

One row per writing command (``ROWS``). Each row puts a user's file or folder at the command's
destination, hashes it, runs the command as a user would (``morph_cli.app.main``) without
``--overwrite`` and checks: exit 1, one message naming the path and ``--overwrite``, the user's
bytes unchanged. Where it is cheap, the row runs again with ``--overwrite``: a folder morph did not
make is still refused (morph deletes only what it wrote), a single file is replaced, with the mode
the umask gives.

``test_every_writing_command_has_a_row`` walks the click tree of the ``morph`` app: a command with
an output option or argument and no row fails it, so a new command cannot skip the rule.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import os
import stat
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Callable

import pytest

from tests.cli.helpers import folder_hash, morph, one_line
from tests.cli.test_resume import TINY

#: options and arguments that name something a command writes
OUTPUT_OPTIONS = {"-o", "--output", "--out", "--json", "--csv", "--dest", "--save"}
OUTPUT_NAMES = {"output", "out", "out_dir", "directory", "dest", "json_path", "csv_path"}

#: commands that write nothing a user names (they print, serve or test); the viewer's "save as a new
#: run" goes through morph edit's own functions; ``weights fetch`` downloads into the Hugging Face
#: cache, whose files are the hub library's (it has no output option to name a user's file)
WRITES_NOTHING = {"check-plugin", "doctor", "list-plugins", "prior info", "view", "weights list", "weights fetch",
                  "assets list"}


@pytest.fixture(autouse=True)
def _with_tiny_plugins(tiny_plugins):
    yield


class Inputs:
    """What the commands read, each made on first use (and once per module)."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder

    @cached_property
    def run(self) -> Path:
        """A finished tiny run (geometry ``tiny``, diffusion ``fake``: 3 steps at 32 px)."""
        folder = self.folder / "finished-run"
        with pytest.MonkeyPatch.context() as monkeypatch:
            assert morph(monkeypatch, "run", *TINY, "-o", folder) == 0
        return folder

    @cached_property
    def motion(self) -> Path:
        path = self.folder / "walk.bvh"
        path.write_text("HIERARCHY\n")  # the destination is refused before the clip is read
        return path

    @cached_property
    def shapes(self) -> Path:
        from tests.prior.conftest import house_shapes, write_shape_folder

        return write_shape_folder(self.folder / "shapes", house_shapes())

    @cached_property
    def prompts(self) -> Path:
        path = self.folder / "prompts.csv"
        path.write_text("prompt\na house\n")
        return path


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Inputs:
    return Inputs(tmp_path_factory.mktemp("overwrite-rule-inputs"))


@dataclass(frozen=True)
class Row:
    """How one command writes, for the test.

    command: its words (``"prior build"``). args(inputs, destination): its argument list.
    user: what the user had at the destination: ``{relative path: bytes}`` for a folder, ``{"": bytes}``
    for a file. overwritten: what ``--overwrite`` does to it: ``"refused"`` (a folder morph did
    not make is still refused), ``"replaced"`` (the file is morph's now), ``None`` (not run here:
    too slow, or the command has no --overwrite).
    destination: the destination's name. flag: the option that allows the write (None: none).
    says: what the refusal advises besides naming the path (default: ``flag``; ``morph run`` advises
    only what it will then accept, and --overwrite does not make it write into a user's folder).
    """

    command: str
    args: Callable[[Inputs, Path], list]
    user: dict
    overwritten: str | None = None
    destination: str = "out"
    flag: str | None = "--overwrite"
    says: str | None = None

    @property
    def is_file(self) -> bool:
        return list(self.user) == [""]


_NOTES = {"notes.txt": b"my notes\n", "textures/my_hand_painted.png": b"\x89PNG mine"}
_A_FILE = {"": b"my own file, not morph's\n"}
_GLB = {"": b"glTF\x02\x00\x00\x00 a mesh of mine"}

ROWS = [
    Row("run", lambda i, out: [*TINY, "-o", out], _NOTES, "refused", says="choose another -o"),
    Row("edit", lambda i, out: [i.run, "--set", "pc1=0.5", "-o", out], _NOTES, "refused"),
    Row("swap-texture", lambda i, out: [i.run, i.run, "-o", out], _NOTES, "refused"),
    Row("animate", lambda i, out: [i.run, i.motion, "-o", out], _NOTES, "refused"),
    Row("render", lambda i, out: [i.run, "-o", out], _A_FILE, "replaced", "turntable.png"),
    Row("vrm", lambda i, out: [i.run, "-o", out], _A_FILE, None, "avatar.vrm"),
    Row("export", lambda i, out: [i.run, "--format", "fbx", "-o", out], _A_FILE, None, "asset.fbx"),
    Row("score", lambda i, out: [i.run, "-p", "a house", "--json", out], _GLB, None, "scores.json"),
    Row("score", lambda i, out: [i.run, "-p", "a house", "--csv", out], _GLB, None, "model.glb"),
    Row("eval", lambda i, out: ["--prompts", i.prompts, "-o", out, "--geom", "tiny", "--diffusion", "fake"],
        {**_NOTES, "report.md": b"# my report\n", "report.json": b"{}\n", "grids/a.png": b"\x89PNG mine"}),
    Row("batch", lambda i, out: [i.prompts, "-o", out, "--geom", "tiny", "--diffusion", "fake"],
        {**_NOTES, "index.jsonl": b'{"mine": 1}\n', "contact_sheet.png": b"\x89PNG mine"}),
    Row("prior build", lambda i, out: [i.shapes, "-o", out, "-k", "2"], _A_FILE, "replaced", "mine.safetensors"),
    Row("bench", lambda i, out: ["prior", "--quick", "--device", "cpu", "--json", out], _A_FILE, None, "bench.json"),
    Row("dev tiny-models", lambda i, out: [out], _NOTES, "refused"),
    Row("metric export-clip", lambda i, out: [i.folder / "no-such-clip", out], _NOTES, "refused"),
    Row("prior fetch", lambda i, out: ["ictface", "--dest", out.parent, "--url", "file:///nonexistent/facekit.zip"],
        {"notes.txt": b"my notes\n"}, None, "FaceXModel", flag=None, says="it is kept"),
    Row("assets fetch", lambda i, out: ["makehuman", "--dest", out.parent, "--url", "file:///nonexistent/assets"],
        {"notes.txt": b"my notes\n"}, None, "makehuman-assets", flag=None, says="it is kept"),
]


def _commands() -> dict:
    """'prior build' -> click command, for every command of the ``morph`` app (plugins' included)."""
    import typer

    from morph_cli.app import app

    found = {}

    def walk(command, words):
        if hasattr(command, "commands"):
            for name, sub in command.commands.items():
                walk(sub, [*words, name])
        else:
            found[" ".join(words)] = command

    walk(typer.main.get_command(app), [])
    return found


def _output_params(command) -> list[str]:
    """The names of a command's options and arguments that name an output (a flag such as --json that only
    switches the printout does not)."""
    named = []
    for param in command.params:
        if getattr(param, "is_flag", False):
            continue
        if param.name in OUTPUT_NAMES or OUTPUT_OPTIONS & set(param.opts):
            named.append(param.name)
    return named


def test_every_writing_command_has_a_row():
    commands = _commands()
    rowed = {row.command for row in ROWS}
    for name, command in sorted(commands.items()):
        outputs = _output_params(command)
        if outputs:
            assert name in rowed, (f"morph {name} writes {outputs} but has no row in ROWS: add one, so that the "
                                   f"overwrite rule is checked for it (docs/guides/files.md)")
        else:
            assert name in rowed or name in WRITES_NOTHING, (
                f"morph {name} is new: add a row to ROWS if it writes anything, else add it to WRITES_NOTHING")
    for row in ROWS:
        assert row.command in commands, f"ROWS names morph {row.command}, which no longer exists"
        has_flag = any("--overwrite" in param.opts for param in commands[row.command].params)
        assert has_flag == (row.flag == "--overwrite"), f"morph {row.command}: --overwrite is {has_flag}"


def _place(row: Row, root: Path) -> tuple[Path, Callable[[], dict]]:
    """The user's file or folder at the destination; returns it and its fingerprint function."""
    destination = root / "user" / row.destination
    if row.is_file:
        destination.parent.mkdir(parents=True)
        destination.write_bytes(row.user[""])
        return destination, lambda: {"": hashlib.sha256(destination.read_bytes()).hexdigest(),
                                     "siblings": sorted(p.name for p in destination.parent.iterdir())}
    for relative, data in row.user.items():
        (destination / relative).parent.mkdir(parents=True, exist_ok=True)
        (destination / relative).write_bytes(data)
    return destination, lambda: {"files": folder_hash(destination),
                                 "siblings": sorted(p.name for p in destination.parent.iterdir())}


def _row_id(row: Row) -> str:
    return f"{row.command}-{row.destination}".replace(" ", "-")


@pytest.mark.parametrize("row", ROWS, ids=_row_id)
def test_a_users_file_or_folder_is_refused_without_overwrite(row, inputs, monkeypatch, capsys, tmp_path):
    destination, fingerprint = _place(row, tmp_path)
    before = fingerprint()
    args = row.args(inputs, destination)
    capsys.readouterr()
    assert morph(monkeypatch, *row.command.split(), *args) == 1
    err = one_line(capsys.readouterr().err)
    assert err.startswith("error: ") and str(destination) in err, err
    if row.says or row.flag:
        assert (row.says or row.flag) in err, err
    assert fingerprint() == before  # not a byte changed, nothing left beside it

    if row.overwritten is None:
        return
    assert morph(monkeypatch, *row.command.split(), *args, "--overwrite") == (1 if row.overwritten == "refused" else 0)
    err = one_line(capsys.readouterr().err)
    if row.overwritten == "refused":
        assert f"refusing to replace {destination} with --overwrite: morph did not create it" in err, err
        assert "notes.txt" in err, err  # it names what it would have deleted
        assert fingerprint() == before
        return
    assert hashlib.sha256(destination.read_bytes()).hexdigest() != before[""]
    assert stat.S_IMODE(destination.stat().st_mode) == 0o666 & ~_umask()  # as the umask gives, not 0600
    assert sorted(p.name for p in destination.parent.iterdir()) == [destination.name]  # no temporary left


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# --- a single file: one writer wins, and a file that appears meanwhile is kept ------------------------

def _write_claimed(path: str, text: str, start, results) -> None:
    from morph.atomic import write_text
    from morph.errors import MorphError
    from morph.owned_folder import claim_file

    start.wait(60)
    try:
        with claim_file(path, f"writer {text}"):
            write_text(path, text)
    except MorphError as exc:
        results.put((text, type(exc).__name__, str(exc)))
        return
    results.put((text, "wrote", ""))


@pytest.mark.parametrize("attempt", range(3))
def test_of_two_writers_started_together_exactly_one_writes(tmp_path, attempt):
    context = multiprocessing.get_context("spawn")
    start, results = context.Barrier(2), context.Queue()
    path = tmp_path / "avatar.vrm"
    processes = [context.Process(target=_write_claimed, args=(str(path), text, start, results)) for text in "ab"]
    for process in processes:
        process.start()
    outcomes = sorted(results.get(timeout=120) for _ in processes)
    for process in processes:
        process.join(60)
    winners = [text for text, outcome, _ in outcomes if outcome == "wrote"]
    assert len(winners) == 1, outcomes
    assert path.read_text() == winners[0]
    (loser,) = [o for o in outcomes if o[1] != "wrote"]
    assert loser[1] in ("FolderInUseError", "OutputExistsError") and str(path) in loser[2], loser
    assert sorted(p.name for p in tmp_path.iterdir()) == ["avatar.vrm"]  # no lock file or temporary left


def test_a_file_that_appears_while_morph_writes_is_kept(tmp_path):
    from morph.atomic import write_text
    from morph.errors import OutputExistsError
    from morph.owned_folder import claim_file

    path = tmp_path / "scores.csv"
    with pytest.raises(OutputExistsError, match="--overwrite") as refusal:
        with claim_file(path, "morph score", option="--csv"):
            path.write_text("saved by another program meanwhile")
            write_text(path, "method,prompt\n")
    assert str(path) in str(refusal.value)
    assert path.read_text() == "saved by another program meanwhile"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scores.csv"]


def test_two_vrm_exports_of_one_file_the_second_is_refused(inputs, monkeypatch, capsys, tmp_path):
    """The audit's case: two ``morph vrm -o FILE`` a moment apart both said "wrote"; now the second is refused."""
    from morph.atomic import write_text
    from morph.owned_folder import claim_file

    out = tmp_path / "avatar.vrm"
    with claim_file(out, "morph vrm"):  # the first export, still writing
        assert morph(monkeypatch, "vrm", inputs.run, "-o", out) == 1
        err = one_line(capsys.readouterr().err)
        assert f"output file {out} is in use: morph vrm (pid {os.getpid()}" in err, err
        write_text(out, "the first export")
    assert morph(monkeypatch, "vrm", inputs.run, "-o", out) == 1  # the first has finished: its file stays
    err = one_line(capsys.readouterr().err)
    assert f"{out} exists; pass --overwrite to replace it" in err, err
    assert out.read_text() == "the first export"


# --- folders a command adds its files to: batch and eval -------------------------------------------

_BATCH_TINY = ["--geom", "tiny", "--diffusion", "fake", *[item for item in TINY if "=" in item],
               "optim.iterations=2", "run.device=cpu"]


def test_batch_with_overwrite_replaces_its_files_and_keeps_the_users_others(monkeypatch, capsys, tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    (out / "index.jsonl").write_text('{"mine": 1}\n')
    prompts = tmp_path / "prompts.txt"
    prompts.write_text("a house\n")
    assert morph(monkeypatch, "batch", prompts, "-o", out, *_BATCH_TINY) == 1  # refused, as in ROWS
    assert morph(monkeypatch, "batch", prompts, "-o", out, *_BATCH_TINY, "--overwrite") == 0, capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "my notes"
    records = (out / "index.jsonl").read_text().splitlines()
    assert '{"mine": 1}' not in records and len(records) >= 1  # a fresh index, not appended to the user's
    assert (out / ".morph-folder").is_file()
    assert morph(monkeypatch, "batch", prompts, "-o", out, *_BATCH_TINY) == 0  # now morph's: re-entered
    assert (out / "index.jsonl").read_text().splitlines()[:len(records)] == records  # its own history, extended
    assert (out / "notes.txt").read_text() == "my notes"


def _report_folder(folder: Path) -> Path:
    (folder / "grids").mkdir(parents=True)
    (folder / "grids" / "0000-old.png").write_bytes(b"old grid")
    (folder / "report.json").write_text('{"old": true}')
    (folder / "report.md").write_text("# old")
    (folder / "notes.txt").write_text("my notes")
    return folder


def test_an_interrupted_report_leaves_the_old_report_and_grids_whole(tmp_path):
    from morph.atomic import replace_together

    folder = _report_folder(tmp_path / "eval")
    before = folder_hash(folder)
    with pytest.raises(KeyboardInterrupt):
        with replace_together(folder) as aside:
            (aside / "grids").mkdir()
            (aside / "grids" / "0000-new.png").write_bytes(b"new grid")
            raise KeyboardInterrupt  # Ctrl-C while the new grids are drawn
    assert folder_hash(folder) == before
    assert sorted(p.name for p in folder.iterdir()) == ["grids", "notes.txt", "report.json", "report.md"]


def test_a_finished_report_replaces_the_old_one_as_a_whole(tmp_path):
    from morph.atomic import replace_together

    folder = _report_folder(tmp_path / "eval")
    with replace_together(folder) as aside:
        (aside / "grids").mkdir()
        (aside / "grids" / "0000-new.png").write_bytes(b"new grid")
        (aside / "report.json").write_text('{"new": true}')
        (aside / "report.md").write_text("# new")
    assert folder_hash(folder) == {"grids/0000-new.png": hashlib.sha256(b"new grid").hexdigest(),
                                   "notes.txt": hashlib.sha256(b"my notes").hexdigest(),
                                   "report.json": hashlib.sha256(b'{"new": true}').hexdigest(),
                                   "report.md": hashlib.sha256(b"# new").hexdigest()}
    assert sorted(p.name for p in folder.iterdir()) == ["grids", "notes.txt", "report.json", "report.md"]
    mask = _umask()
    assert stat.S_IMODE((folder / "grids").stat().st_mode) == 0o777 & ~mask
    assert stat.S_IMODE((folder / "report.json").stat().st_mode) == 0o666 & ~mask
