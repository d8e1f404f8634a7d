"""What ``morph score`` scores: paths with one prompt, a prompts file, or a comparison table.

A prompts file maps run folders or mesh files to prompts, as JSON — an object
``{"runs/captain": "an old sea captain", …}`` or a list of ``{"path": …, "prompt": …}`` — or as
CSV with the header ``path,prompt``. Paths are relative to the file's folder.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Sequence

from ..errors import InputFileError, UsageError
from .compare import read_comparison_table
from .score import ScoreTarget

__all__ = ["read_prompts_file", "build_targets"]


def read_prompts_file(path: str | Path) -> dict[Path, str]:
    """{resolved path: prompt} from a JSON or CSV prompts file."""
    path = Path(path)
    if not path.is_file():
        raise InputFileError(f"prompts file {path} does not exist")
    text = path.read_text(encoding="utf-8")
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise InputFileError(f"prompts file {path} is not valid JSON: {exc}") from exc
        if isinstance(data, dict):
            pairs = list(data.items())
        elif isinstance(data, list) and all(isinstance(r, dict) and {"path", "prompt"} <= set(r) for r in data):
            pairs = [(r["path"], r["prompt"]) for r in data]
        else:
            raise InputFileError(f"prompts file {path} must be a JSON object {{path: prompt}} or a list of "
                             f"{{\"path\": …, \"prompt\": …}} objects")
    else:
        reader = csv.DictReader(text.splitlines())
        if not {"path", "prompt"} <= set(reader.fieldnames or []):
            raise InputFileError(f"prompts file {path} needs the CSV header `path,prompt`")
        pairs = [(r["path"], r["prompt"]) for r in reader]
    prompts = {}
    for where, prompt in pairs:
        if not str(where).strip() or not isinstance(prompt, str) or not prompt.strip():
            raise InputFileError(f"prompts file {path}: entry {where!r} needs a path and a non-empty prompt")
        prompts[(path.parent / str(where).strip()).resolve()] = prompt.strip()
    if not prompts:
        raise InputFileError(f"prompts file {path} is empty")
    return prompts


def build_targets(paths: Sequence[Path], prompt: str | None = None, prompts_file: Path | None = None,
                  compare: Path | None = None) -> list[ScoreTarget]:
    """Targets from the command line: exactly one source of prompts (or run folders' own prompts)."""
    given = [name for name, value in (("--prompt", prompt), ("--prompts", prompts_file), ("--compare", compare))
             if value is not None]
    if len(given) > 1:
        raise UsageError(f"{' and '.join(given)} cannot be combined; pass one of them")
    if compare is not None:
        if paths:
            raise UsageError("--compare takes its meshes from the table; pass no paths with it")
        return [ScoreTarget(e.path, e.prompt, e.method) for e in read_comparison_table(compare)]
    if prompts_file is not None:
        prompts = read_prompts_file(prompts_file)
        if not paths:
            return [ScoreTarget(p, text) for p, text in prompts.items()]
        missing = [str(p) for p in paths if Path(p).resolve() not in prompts]
        if missing:
            raise InputFileError(f"{prompts_file} has no prompt for {', '.join(missing)}")
        return [ScoreTarget(Path(p), prompts[Path(p).resolve()]) for p in paths]
    if not paths:
        raise UsageError("nothing to score: pass run folders or mesh files, a --prompts file or a --compare table")
    return [ScoreTarget(Path(p), prompt) for p in paths]
