"""``morph eval``'s report: Table 5.1 (mean MV-CLIP and win ratio per system), the per-prompt table.

``scores`` are one dict per (system, prompt row) with ``system``, ``row`` (the prompt set's
index), ``name`` (its batch folder name, unique per row), ``prompt``, ``color`` and ``shape``.
The table follows the thesis (§5.2, Table 5.1): per system the mean score over the prompts, and
the win ratio — the fraction of prompts for which the system's mesh scores highest among all
systems' meshes, ties sharing the win (:func:`morph.scoring.compare.win_ratios`).
"""

from __future__ import annotations

from typing import Mapping, Sequence

from .compare import summarise_methods

__all__ = ["KINDS", "evaluation_table", "prompt_winners", "report_markdown"]

KINDS = ("color", "shape")


def evaluation_table(scores: Sequence[Mapping], systems: Sequence[str]) -> list[dict]:
    """Table 5.1: per system (in ``systems`` order) prompts, mean_color, mean_shape, win_ratio_color, win_ratio_shape."""
    rows = [{"method": s["system"], "prompt": s["name"], **{k: float(s[k]) for k in KINDS}} for s in scores]
    summary = {entry["method"]: entry for entry in summarise_methods(rows, KINDS)}
    return [{"system": system, **{k: v for k, v in summary[system].items() if k != "method"}} for system in systems]


def prompt_winners(scores: Sequence[Mapping], kind: str) -> list[str]:
    """The systems with the highest ``kind`` score among ``scores`` (one prompt's; several on a tie)."""
    best = max(float(s[kind]) for s in scores)
    return [str(s["system"]) for s in scores if float(s[kind]) == best]


def _cell(value: float, bold: bool) -> str:
    return f"**{value:.2f}**" if bold else f"{value:.2f}"


def report_markdown(protocol: Mapping, table: Sequence[Mapping], prompts: Sequence[Mapping],
                    left_out: Sequence[Mapping]) -> str:
    """The report as Markdown: protocol, Table 5.1, the per-prompt table, grids, prompts left out."""
    lines = ["# MV-CLIP evaluation", "",
             f"{protocol['prompts']} prompts ({protocol['prompt_set']}); views: front, left, back, right, "
             f"{protocol['views']}, {protocol['size']} px; color = albedo × shading, shape = textureless shading; "
             f"metric `{protocol['metric']}` ({protocol['metric_model']}), renderer `{protocol['renderer']}`.", "",
             "## Table 5.1", "",
             "| Model | MV-CLIP color (↑) | MV-CLIP shape (↑) | win ratio color (↑) | win ratio shape (↑) |",
             "|---|---:|---:|---:|---:|"]
    if table:
        best = {key: max(entry[key] for entry in table) for key in
                ("mean_color", "mean_shape", "win_ratio_color", "win_ratio_shape")}
        for entry in table:
            cells = [_cell(entry[key], entry[key] == best[key]) for key in best]
            lines.append(f"| {entry['system']} | " + " | ".join(cells) + " |")
    lines += ["", f"Means and win ratios over the {len(prompts)} prompt(s) that every system has a mesh for; "
                  "ties share a win.", "", "## Per prompt", ""]
    systems = [entry["system"] for entry in table]
    lines.append("| # | prompt | seed | " + " | ".join(f"{s} color / shape" for s in systems)
                 + " | best color | best shape | grid |")
    lines.append("|---|---|---|" + "---:|" * len(systems) + "---|---|---|")
    for prompt in prompts:
        by_system = {s["system"]: s for s in prompt["scores"]}
        cells = [f"{by_system[s]['color']:.2f} / {by_system[s]['shape']:.2f}" for s in systems]
        lines.append(f"| {prompt['row']} | {_escape(prompt['prompt'])} | {prompt['seed']} | " + " | ".join(cells)
                     + f" | {', '.join(prompt['best_color'])} | {', '.join(prompt['best_shape'])} | "
                     + f"[png]({prompt['grid']}) |")
    if prompts:
        lines += ["", "## Grids", "", "Rows: systems; columns: front, left, back, right in color, then the same "
                  "four textureless (shape).", ""]
        lines += [f"![{_escape(prompt['prompt'])}]({prompt['grid']})" for prompt in prompts]
    if left_out:
        lines += ["", "## Left out", "", "Prompts without a mesh from every system (not in the tables above):", ""]
        lines += [f"- {entry['row']} {_escape(entry['prompt'])}: no mesh from {', '.join(entry['missing'])}"
                  for entry in left_out]
    return "\n".join(lines) + "\n"


def _escape(text: str) -> str:
    return str(text).replace("|", "\\|")
