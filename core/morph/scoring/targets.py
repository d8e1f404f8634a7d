"""What ``morph score`` scores: paths with one prompt, a prompts file, or a comparison table.

A prompts file maps run folders or mesh files to prompts: a prompt table (:mod:`morph.prompt_table`,
README "Prompt tables") with ``path`` and ``prompt`` columns — CSV with the header ``path,prompt``
(``.csv`` or any suffix but the JSON ones), a JSON object ``{"runs/captain": "an old sea captain", …}``
or list of ``{"path": …, "prompt": …}`` (``.json``), or JSONL. Paths are relative to the file's folder.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from ..errors import InputFileError, PromptTableError, UsageError
from ..prompt_table import read_table
from .compare import read_comparison_table
from .score import ScoreTarget

__all__ = ["read_prompts_file", "build_targets"]


def read_prompts_file(path: str | Path) -> dict[Path, str]:
    """{resolved path: prompt} from a prompt table with ``path`` and ``prompt`` columns."""
    path = Path(path)
    prompts = {}
    for row in read_table(path, ("path", "prompt"), "prompts file"):
        where, prompt = row.text("path"), row.text("prompt")
        if not where or not prompt:
            raise PromptTableError(f"{row.source}: entry {where!r} needs a path and a non-empty prompt")
        prompts[(path.parent / where).resolve()] = prompt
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
