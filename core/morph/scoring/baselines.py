"""Other tools' meshes for ``morph eval``: one folder per baseline, one mesh per prompt, found by name.

The naming rule: for the prompt set's row ``r`` (prompt text ``p``), baseline folder ``DIR`` holds

* a mesh file ``DIR/<name>.<ext>``, or
* a folder ``DIR/<name>/`` with exactly one mesh file in it (an exporter's folder, e.g.
  threestudio's ``it10000-export/`` holding ``model.obj``, ``model.mtl`` and its texture),

where ``<name>`` is, tried in this order, the row's batch folder name ``<index>-<slug>`` (e.g.
``0000-a-young-peruvian-soccer-player-with-an-a``: needed when one prompt appears twice, with two
seeds), the slug alone (``a-young-peruvian-soccer-player-with-an-a``: :func:`morph.batch.prompts.slugify`,
ASCII, lowercase, dashes, at most 40 characters) or the prompt text exactly as written.
``<ext>`` is one of :data:`MESH_SUFFIXES` (any case). The first name that finds a mesh decides;
two meshes under that name (``a-knight.obj`` and ``a-knight.glb``, or two in its folder) is an
error naming both, so that a stray export is never scored by accident. Rows whose prompts share
a slug (one prompt with two seeds) share ``<slug>.<ext>`` unless ``<index>-<slug>.<ext>`` exists.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

from ..batch.prompts import BatchRow, slugify
from ..errors import EvaluationError

__all__ = ["MESH_SUFFIXES", "Baseline", "parse_baseline", "find_baseline_meshes", "candidate_names",
           "missing_message"]

#: mesh files a baseline may hold (read by :func:`morph.io.mesh_file.load_mesh_file`)
MESH_SUFFIXES = (".obj", ".glb", ".gltf", ".ply", ".usd", ".usda", ".usdc")


@dataclass(frozen=True)
class Baseline:
    """A system to compare against: its ``name`` in the tables and the folder of its meshes."""

    name: str
    folder: Path


def parse_baseline(text: str) -> Baseline:
    """``NAME=DIR`` (the ``--baseline`` option) -> :class:`Baseline`; the folder must exist."""
    name, sep, folder = text.partition("=")
    name, folder = name.strip(), folder.strip()
    if not sep or not name or not folder:
        raise EvaluationError(f"--baseline {text!r} is not NAME=DIR; e.g. --baseline mvdream=baselines/mvdream")
    path = Path(folder).expanduser()
    if not path.is_dir():
        raise EvaluationError(f"baseline {name!r}: {path} is not a folder; pass the folder that holds its meshes "
                              f"(one per prompt, named by the prompt's slug)")
    return Baseline(name, path)


def candidate_names(row: BatchRow) -> list[str]:
    """The names a baseline's mesh for ``row`` may carry, in the order they are tried."""
    return list(dict.fromkeys([row.name, slugify(row.prompt), row.prompt]))


def _meshes_in(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in MESH_SUFFIXES)


def _candidates(folder: Path, row: BatchRow, listing: Mapping[str, list[Path]]) -> list[Path]:
    found: list[Path] = []
    for name in candidate_names(row):
        found += listing.get(name, [])
        sub = folder / name
        if "/" not in name and sub.is_dir():
            found += _meshes_in(sub)
        if found:
            return found
    return found


def find_baseline_meshes(baselines: Sequence[Baseline], rows: Sequence[BatchRow]) -> dict[str, dict[int, Path | None]]:
    """{baseline name: {row index: mesh path, or None where the folder has none}}.

    Raises ``EvaluationError`` where a row has more than one candidate, or for a duplicate name.
    """
    names = [b.name for b in baselines]
    duplicate = next((n for n in names if names.count(n) > 1), None)
    if duplicate is not None:
        raise EvaluationError(f"baseline name {duplicate!r} is given twice; give each --baseline its own NAME")
    found: dict[str, dict[int, Path | None]] = {}
    for baseline in baselines:
        listing: dict[str, list[Path]] = {}
        for path in _meshes_in(baseline.folder):
            listing.setdefault(path.stem, []).append(path)
        meshes: dict[int, Path | None] = {}
        for row in rows:
            candidates = _candidates(baseline.folder, row, listing)
            if len(candidates) > 1:
                raise EvaluationError(f"baseline {baseline.name!r} has {len(candidates)} meshes for prompt "
                                      f"{row.prompt!r}: {', '.join(str(c) for c in candidates)}; keep one")
            meshes[row.index] = candidates[0] if candidates else None
        found[baseline.name] = meshes
    return found


def missing_message(baselines: Sequence[Baseline], found: Mapping[str, Mapping[int, Path | None]],
                    rows: Sequence[BatchRow]) -> str | None:
    """One line naming every baseline mesh that is missing (and the names looked for), or None."""
    by_index = {row.index: row for row in rows}
    parts = []
    for baseline in baselines:
        missing = [by_index[i] for i, path in found[baseline.name].items() if path is None]
        if missing:
            first = missing[0]
            looked = " or ".join(f"{n}.obj|glb|usd…" for n in candidate_names(first)[:2])
            parts.append(f"{baseline.name!r} ({baseline.folder}) lacks {len(missing)} of {len(rows)}: "
                         + "; ".join(repr(r.prompt) for r in missing)
                         + f" (for the first it looked for {looked} or a folder of that name)")
    if not parts:
        return None
    return ("baseline meshes missing: " + " | ".join(parts)
            + ". Add them (named by the prompt's slug), or pass --skip-missing to leave those prompts out")
