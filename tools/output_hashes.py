"""Record and compare what two tiny reference runs write: the check that a refactor changes no output.

    python tools/output_hashes.py record OUT            # tiny body + ictface runs -> OUT/, OUT/sha256.txt
    python tools/output_hashes.py compare BEFORE AFTER  # exit 1 unless every file is the same

``record`` writes the tiny random-weight models (``morph dev tiny-models --no-extras``), then runs
``morph run`` twice with a fixed seed, ``run.deterministic=on``, on the CPU, for six steps at
32/64 pixels (about a minute on one core): ``body`` (16 shapes, 8 components) with the tiny
MVDream, and ``ictface`` (the real ICT FaceKit: ``MORPH_ICT_FACEKIT``) with the tiny SD 1.5. A run
records its own paths (``config.yaml`` holds ``run.output`` and the model paths), so both runs go
to one fixed scratch folder (:data:`SCRATCH`, locked while in use) and are moved to ``OUT``
afterwards: records made from two commits are then comparable. ``OUT/sha256.txt`` lists the
SHA-256 of every file, as ``sha256sum`` prints it.

``compare`` passes when both records hold the same files and each file has the same SHA-256,
except where the bytes hold wall-clock time, which no two runs share:

* ``log.jsonl``: equal line by line once the timing keys (``seconds``, ``*_seconds``, ``*_ms`` …)
  are dropped;
* ``run.json``: equal without ``created``, the timing keys, and its own record of ``log.jsonl``
  (a hash of bytes that hold timings) and ``field.pt``;
* ``field.pt``: equal tensor by tensor (``torch.equal``, same dtype and shape) where the bytes differ.

Every other file (meshes, USD, textures, previews, ``config.yaml``, coefficients) must be equal
byte for byte. This is the check issue #25 asked of its refactor; run it on the commit before a
refactor's first commit and on its last one.
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any, Iterator

#: where both runs are written before they move to the record's folder: runs record their paths
SCRATCH = Path(tempfile.gettempdir()) / "morph-output-hashes"
HASHES = "sha256.txt"
RUNS = ("body", "ictface")
#: the settings both runs share: seeded, deterministic, small and short
COMMON = ("run.seed=0", "run.deterministic=on", "run.device=cpu", "optim.iterations=6",
          "schedule.low_resolution=32", "schedule.high_resolution=64", "schedule.low_resolution_steps=3",
          "appearance.log2_table_size=12", "run.texture_resolution=32", "run.turntable_resolution=32",
          "run.preview_resolution=32", "run.preview_every=3", "run.checkpoint_every=3")
#: keys of log.jsonl and run.json whose values are wall-clock time
TIMING_KEYS = {"seconds", "timings", "elapsed", "wall_seconds", "duration", "started", "finished", "time", "timing"}


def run_commands(scratch: Path) -> dict[str, list[str]]:
    """The ``morph run`` argument lists of both runs, writing into ``scratch/<name>``."""
    tiny = scratch / "tiny"
    return {
        "body": ["run", "--geom", "body", "geometry.num_shapes=16", "geometry.num_components=8",
                 "--diffusion", "mvdream", "--diffusion-path", str(tiny / "mvdream/sd-v2.1-base-4view.pt"),
                 f"diffusion.text_encoder={tiny / 'sd21-text'}", f"diffusion.unet_config={tiny / 'mvdream/unet_config.json'}",
                 "--prompt", "an old sea captain", "-o", str(scratch / "body"), *COMMON],
        "ictface": ["run", "--geom", "ictface", "--diffusion", "sd15", "--diffusion-path", str(tiny / "sd15"),
                    "--prompt", "a weathered fisherman", "-o", str(scratch / "ictface"), *COMMON],
    }


@contextlib.contextmanager
def _scratch() -> Iterator[Path]:
    """The scratch folder, emptied, held under a lock so two records never share it."""
    SCRATCH.parent.mkdir(parents=True, exist_ok=True)
    with open(SCRATCH.parent / f"{SCRATCH.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        shutil.rmtree(SCRATCH, ignore_errors=True)
        SCRATCH.mkdir()
        try:
            yield SCRATCH
        finally:
            shutil.rmtree(SCRATCH, ignore_errors=True)


def _morph(arguments: list[str]) -> None:
    done = subprocess.run([sys.executable, "-m", "morph_cli", *arguments], capture_output=True, text=True)
    if done.returncode != 0:
        tail = (done.stderr or done.stdout).strip().splitlines()[-5:]
        raise SystemExit(f"morph {' '.join(arguments[:3])} … failed (exit {done.returncode}):\n" + "\n".join(tail))


def sha256_lines(folder: Path) -> list[str]:
    """``<sha256>  <relative path>`` for every file under the record's run folders, sorted by path."""
    files = sorted(path for name in RUNS for path in (folder / name).rglob("*") if path.is_file())
    return [f"{hashlib.sha256(path.read_bytes()).hexdigest()}  {path.relative_to(folder).as_posix()}"
            for path in files]


def record(out: Path) -> Path:
    """Run both reference runs and move them to ``out`` (which must not exist); returns ``out/sha256.txt``."""
    if out.exists():
        raise SystemExit(f"{out} exists: give a new folder (a record is never written over)")
    with _scratch() as scratch:
        # the runs need sd15, mvdream and sd21-text only: the other plugins' extras (a tiny CLIP and its ONNX
        # export, ~20 s) are not part of a record
        _morph(["dev", "tiny-models", str(scratch / "tiny"), "--no-extras"])
        for name, arguments in run_commands(scratch).items():
            print(f"recording the {name} run …", file=sys.stderr)
            _morph(arguments)
        out.mkdir(parents=True)
        for name in RUNS:
            shutil.move(str(scratch / name), str(out / name))
    (out / HASHES).write_text("\n".join(sha256_lines(out)) + "\n", encoding="utf-8")
    return out / HASHES


def _hashes(folder: Path) -> dict[str, str]:
    path = folder / HASHES
    if not path.is_file():
        raise SystemExit(f"{folder} is not a record: it has no {HASHES} (make one with `record`)")
    return {line.split("  ", 1)[1]: line.split("  ", 1)[0] for line in path.read_text().splitlines() if line.strip()}


def without_timing(value: Any) -> Any:
    """``value`` (parsed JSON) without the keys that hold wall-clock time, at any depth."""
    if isinstance(value, dict):
        return {key: without_timing(item) for key, item in value.items()
                if key not in TIMING_KEYS and not key.endswith(("_seconds", "_ms"))}
    if isinstance(value, list):
        return [without_timing(item) for item in value]
    return value


def _same_log(a: Path, b: Path) -> bool:
    lines_a, lines_b = a.read_text().splitlines(), b.read_text().splitlines()
    return len(lines_a) == len(lines_b) and all(
        without_timing(json.loads(x)) == without_timing(json.loads(y)) for x, y in zip(lines_a, lines_b))


def _run_document(path: Path) -> Any:
    document = without_timing(json.loads(path.read_text()))
    document.pop("created", None)
    for name in ("log.jsonl", "field.pt"):  # compared on their own, without their timings / pickle bytes
        document.get("files", {}).pop(name, None)
    return document


def _same_tensors(a: Path, b: Path) -> bool:
    import torch

    def equal(x: Any, y: Any) -> bool:
        if isinstance(x, torch.Tensor):
            return isinstance(y, torch.Tensor) and x.dtype == y.dtype and x.shape == y.shape and torch.equal(x, y)
        if isinstance(x, dict):
            return isinstance(y, dict) and x.keys() == y.keys() and all(equal(x[k], y[k]) for k in x)
        if isinstance(x, (list, tuple)):
            return isinstance(y, (list, tuple)) and len(x) == len(y) and all(map(equal, x, y))
        return x == y

    return equal(torch.load(a, map_location="cpu", weights_only=False), torch.load(b, map_location="cpu",
                                                                                   weights_only=False))


def compare(before: Path, after: Path) -> list[tuple[str, str, bool]]:
    """(file, how it was compared, equal) for every file of either record, sorted by file."""
    hashes_before, hashes_after = _hashes(before), _hashes(after)
    rows = []
    for name in sorted(set(hashes_before) | set(hashes_after)):
        if name not in hashes_before or name not in hashes_after:
            rows.append((name, f"only in {after if name in hashes_after else before}", False))
        elif hashes_before[name] == hashes_after[name]:
            rows.append((name, "identical bytes", True))
        elif name.endswith("log.jsonl"):
            rows.append((name, "equal without timing keys", _same_log(before / name, after / name)))
        elif name.endswith("run.json"):
            rows.append((name, "equal without created, timings and the log.jsonl/field.pt records",
                         _run_document(before / name) == _run_document(after / name)))
        elif name.endswith(".pt"):
            rows.append((name, "equal tensors", _same_tensors(before / name, after / name)))
        else:
            rows.append((name, "bytes differ", False))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("record", help="run the two reference runs into a new folder").add_argument("out", type=Path)
    comparing = commands.add_parser("compare", help="compare two records; exit 1 on any difference")
    comparing.add_argument("before", type=Path)
    comparing.add_argument("after", type=Path)
    args = parser.parse_args(argv)
    if args.command == "record":
        print(record(args.out))
        return 0
    rows = compare(args.before, args.after)
    for name, how, equal in rows:
        print(f"{'same' if equal else 'DIFFERENT':9}  {how:68}  {name}")
    different = [name for name, _, equal in rows if not equal]
    print(f"{len(rows) - len(different)} of {len(rows)} files the same"
          + (f"; different: {', '.join(different)}" if different else ""))
    return 1 if different else 0


if __name__ == "__main__":
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    sys.exit(main())
