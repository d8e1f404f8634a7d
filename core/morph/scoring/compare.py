"""Comparing methods over prompts: the comparison table format and the MV-CLIP win ratio (thesis Table 5.1).

A comparison table lists one mesh per method and prompt, as CSV with a header row::

    method,prompt,path
    morph,an old sea captain,runs/captain
    mvdream,an old sea captain,baselines/mvdream/captain.glb

or as JSON, a list of ``{"method": …, "prompt": …, "path": …}`` objects (or JSONL): a prompt table
(:mod:`morph.prompt_table`, README "Prompt tables"). ``path`` is a morph run folder or a mesh file
(OBJ/GLB/…) and is resolved relative to the table's own folder.

Win ratio of a method (per render kind, "color" or "shape"): the fraction of prompts for which
its mesh has the highest score among all methods' meshes for that prompt — a retrieval
precision where the other methods' meshes are the distractors. Exact ties share the win
equally, so the ratios of all methods sum to 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping, Sequence

from ..errors import EvaluationError, PromptTableError
from ..prompt_table import read_table

__all__ = ["ComparisonEntry", "read_comparison_table", "win_ratios", "summarise_methods", "TABLE_COLUMNS"]

TABLE_COLUMNS = ("method", "prompt", "path")


@dataclass(frozen=True)
class ComparisonEntry:
    """One mesh of a comparison: ``path`` is absolute (resolved against the table's folder)."""

    method: str
    prompt: str
    path: Path


def read_comparison_table(path: str | Path) -> list[ComparisonEntry]:
    """Read a comparison table (CSV, JSON, JSONL); every method must have exactly one mesh per prompt."""
    path = Path(path)
    entries = []
    for row in read_table(path, TABLE_COLUMNS, "comparison table"):
        values = {c: row.text(c) for c in TABLE_COLUMNS}
        empty = [c for c, v in values.items() if not v]
        if empty:
            raise PromptTableError(f"comparison table {row.source}: empty {', '.join(empty)}")
        entries.append(ComparisonEntry(values["method"], values["prompt"], (path.parent / values["path"]).resolve()))
    check_complete((e.method, e.prompt) for e in entries)
    return entries


def check_complete(pairs: Iterable[tuple[str, str]]) -> None:
    """Raise unless every method appears exactly once for every prompt."""
    pairs = list(pairs)
    seen: set[tuple[str, str]] = set()
    for method, prompt in pairs:
        if (method, prompt) in seen:
            raise EvaluationError(f"method {method!r} has more than one mesh for prompt {prompt!r}; a comparison "
                             f"takes one mesh per method and prompt")
        seen.add((method, prompt))
    methods = sorted({m for m, _ in pairs})
    prompts = sorted({p for _, p in pairs})
    missing = [(m, p) for m in methods for p in prompts if (m, p) not in seen]
    if missing:
        method, prompt = missing[0]
        raise EvaluationError(f"method {method!r} has no mesh for prompt {prompt!r} ({len(missing)} pair(s) missing); "
                         f"every method needs one mesh for every prompt")


def win_ratios(scores: Mapping[tuple[str, str], float]) -> dict[str, float]:
    """{(method, prompt): score} -> {method: fraction of prompts it wins}; ties share the win."""
    check_complete(scores)
    methods = sorted({m for m, _ in scores})
    prompts = sorted({p for _, p in scores})
    wins = dict.fromkeys(methods, 0.0)
    for prompt in prompts:
        best = max(scores[(m, prompt)] for m in methods)
        winners = [m for m in methods if scores[(m, prompt)] == best]
        for method in winners:
            wins[method] += 1.0 / len(winners)
    return {m: wins[m] / len(prompts) for m in methods}


def summarise_methods(rows: Sequence[Mapping], kinds: Sequence[str] = ("color", "shape")) -> list[dict]:
    """Per method (in first-seen order): prompt count, mean score and win ratio of each kind.

    ``rows``: dicts with ``method``, ``prompt`` and one score per kind (e.g. ``color``, ``shape``).
    """
    methods = list(dict.fromkeys(str(r["method"]) for r in rows))
    summary = {m: {"method": m, "prompts": sum(1 for r in rows if r["method"] == m)} for m in methods}
    for kind in kinds:
        scores = {(str(r["method"]), str(r["prompt"])): float(r[kind]) for r in rows}
        ratios = win_ratios(scores)
        for method in methods:
            values = [float(r[kind]) for r in rows if r["method"] == method]
            summary[method][f"mean_{kind}"] = sum(values) / len(values)
            summary[method][f"win_ratio_{kind}"] = ratios[method]
    return [summary[m] for m in methods]
