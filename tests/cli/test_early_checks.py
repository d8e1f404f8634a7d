"""Mistakes found before any work: bad output paths, `render -o` onto a file, `view` of nothing, …

Each test checks the exit code, the one-line message and that the user's files are unchanged
(hashed before and after); "before any model loads" is shown by a diffusion plugin that counts
its constructions.
"""

from __future__ import annotations

import os
import time

import pytest

from morph.registry import register_plugin, unregister_plugin
from morph.testing.fakes import FakeDiffusionPrior
from tests.cli.helpers import folder_hash, morph, one_line
from tests.cli.test_resume import TINY


class CountingDiffusion(FakeDiffusionPrior):
    name = "counting"
    built = 0

    def __init__(self, config=None) -> None:
        CountingDiffusion.built += 1
        super().__init__(config)


@pytest.fixture(autouse=True)
def _plugins(tiny_plugins):
    register_plugin("diffusion", CountingDiffusion)
    CountingDiffusion.built = 0
    yield
    unregister_plugin("diffusion", CountingDiffusion.name)


COUNTING = [arg if arg != "fake" else "counting" for arg in TINY]


def _error(capsys) -> str:
    return one_line(capsys.readouterr().err)


def test_render_refuses_to_overwrite_a_file_without_overwrite(monkeypatch, capsys, tmp_path):
    run = tmp_path / "run"
    assert morph(monkeypatch, "run", *TINY, "-o", run) == 0
    essay = tmp_path / "essay.txt"
    essay.write_text("three weeks of work")
    before = folder_hash(tmp_path)
    capsys.readouterr()
    assert morph(monkeypatch, "render", run, "-o", essay, "--size", "16") == 1
    assert _error(capsys) == f"error: {essay} exists; pass --overwrite to replace it, or choose another -o"
    assert folder_hash(tmp_path) == before
    assert morph(monkeypatch, "render", run, "-o", essay, "--size", "16", "--overwrite") == 0
    assert essay.read_bytes().startswith(b"\x89PNG")
    assert morph(monkeypatch, "render", run, "--size", "16") == 0  # the run's own turntable.png: its default
    from morph.run.folder import is_complete

    assert is_complete(run)


def _bad_paths(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    paths = [(tmp_path / "notes.txt" / "run", f"{tmp_path / 'notes.txt'} on the way is a file, not a folder; "
                                              f"check the path, or choose another output path (-o)"),
             (tmp_path / "notes.txt", "it is a file, not a folder; check the path, or choose another output "
                                      "path (-o)"),
             ("/proc/morph-test/run", "/proc is a system file system, not a place for outputs; choose another "
                                      "output path (-o)")]
    if os.geteuid() != 0:  # root writes into read-only folders
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o555)
        paths.append((locked / "run", "permission denied; choose another output path (-o) in a folder you can "
                                      "write to"))
    return paths


def test_a_bad_output_folder_fails_before_any_model_loads(monkeypatch, capsys, tmp_path):
    for path, reason in _bad_paths(tmp_path):
        before = folder_hash(tmp_path)
        began = time.perf_counter()
        assert morph(monkeypatch, "run", *COUNTING, "-o", path) == 1
        err = _error(capsys)
        assert err == f"error: cannot write output folder {path}: {reason}", err
        assert CountingDiffusion.built == 0 and time.perf_counter() - began < 5
        assert folder_hash(tmp_path) == before


def test_edit_and_batch_check_their_output_folder_first(monkeypatch, capsys, tmp_path):
    run = tmp_path / "run"
    assert morph(monkeypatch, "run", *TINY, "-o", run) == 0
    (tmp_path / "p.txt").write_text("a house\n")
    capsys.readouterr()
    before = folder_hash(tmp_path)
    target = "/proc/morph-test/out"
    reason = "/proc is a system file system, not a place for outputs; choose another output path (-o)"
    assert morph(monkeypatch, "edit", run, "--set", "pc1=0.1", "-o", target) == 1
    assert _error(capsys) == f"error: cannot write output folder {target}: {reason}"
    assert morph(monkeypatch, "batch", tmp_path / "p.txt", "-o", target, "--geom", "tiny", "--diffusion",
                 "counting") == 1
    assert _error(capsys) == f"error: cannot write output folder {target}: {reason}"
    assert CountingDiffusion.built == 0 and folder_hash(tmp_path) == before


def test_view_of_a_missing_path_fails_before_a_server_starts(monkeypatch, capsys, tmp_path):
    import morph.view.launch as launch

    started = []
    monkeypatch.setattr(launch, "start_server", lambda *a, **k: started.append(a) or pytest.fail("server started"))
    missing = tmp_path / "nosuch"
    assert morph(monkeypatch, "view", missing) == 1
    assert _error(capsys) == (f"error: {missing} does not exist; `morph view` takes a run folder, an animation "
                              f"folder or a batch folder (with index.jsonl)")
    (tmp_path / "empty").mkdir()
    assert morph(monkeypatch, "view", tmp_path / "empty") == 1
    assert "is neither a morph run folder nor a batch folder" in _error(capsys)
    assert started == []


def test_a_failed_fetch_leaves_no_empty_cache_folder(monkeypatch, capsys, tmp_path):
    cache = tmp_path / "cache"
    monkeypatch.setenv("MORPH_CACHE_DIR", str(cache))
    monkeypatch.delenv("MORPH_ICT_FACEKIT", raising=False)
    assert morph(monkeypatch, "prior", "fetch", "ictface", "--url", "http://127.0.0.1:9/facekit.tar.gz") == 1
    err = _error(capsys)
    assert err.startswith("error: could not download http://127.0.0.1:9/facekit.tar.gz") and "Traceback" not in err
    assert not cache.exists()


def test_resume_and_overwrite_together_are_refused(monkeypatch, capsys, tmp_path):
    run = tmp_path / "run"
    assert morph(monkeypatch, "run", *TINY, "run.keep_checkpoint=true", "-o", run) == 0
    capsys.readouterr()
    before = folder_hash(run)
    assert morph(monkeypatch, "run", "--resume", "--overwrite", "-o", run) == 1
    assert _error(capsys) == (f"error: --resume and --overwrite contradict each other: --resume continues the run in "
                              f"{run}, --overwrite deletes it and starts again; pass only one of them")
    assert folder_hash(run) == before


def test_repeated_prompts_in_a_batch_are_warned_about_unless_rows_give_seeds(monkeypatch, capsys, tmp_path):
    settings = ["--geom", "tiny", "--diffusion", "fake", "optim.iterations=1", "run.device=cpu",
                *[arg for arg in TINY if "=" in arg]]
    prompts = tmp_path / "p.txt"
    prompts.write_text("a house\na tower\n# a comment\na house\n")
    assert morph(monkeypatch, "batch", prompts, "-o", tmp_path / "out", *settings) == 0
    err = one_line(capsys.readouterr().err)
    assert (f"warning: {prompts}: lines 1, 4 repeat the prompt 'a house' with the same settings; they get the same "
            f"seed and make the same asset — give each row its own seed (a seed column or key) or remove the "
            f"copies") in err
    seeded = tmp_path / "p.csv"
    seeded.write_text("prompt,seed\na house,1\na house,2\n")
    assert morph(monkeypatch, "batch", seeded, "-o", tmp_path / "out2", *settings) == 0
    assert "repeat the prompt" not in capsys.readouterr().err
