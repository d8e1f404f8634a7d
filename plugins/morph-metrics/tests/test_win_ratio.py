"""The win ratio and comparison tables (thesis Table 5.1), on hand-made score tables."""

from __future__ import annotations

import json

import pytest

from morph.errors import MorphError
from morph.scoring.compare import read_comparison_table, summarise_methods, win_ratios

# six prompts, four methods: "ours" wins five, "mvdream" one — thesis Table 5.1, color column
COLOR_WINNERS = ["ours", "ours", "mvdream", "ours", "ours", "ours"]


def table(winners: list[str], methods=("dreamfusion", "magic3d", "mvdream", "ours")) -> dict:
    scores = {}
    for i, winner in enumerate(winners):
        for j, method in enumerate(methods):
            scores[(method, f"prompt {i}")] = 30.0 if method == winner else 20.0 + j
    return scores


def test_win_ratio_is_the_fraction_of_prompts_won():
    ratios = win_ratios(table(COLOR_WINNERS))
    assert ratios == pytest.approx({"dreamfusion": 0.0, "magic3d": 0.0, "mvdream": 1 / 6, "ours": 5 / 6})


def test_ties_share_the_win_and_ratios_sum_to_one():
    scores = {("a", "p1"): 25.0, ("b", "p1"): 25.0, ("c", "p1"): 20.0,
              ("a", "p2"): 21.0, ("b", "p2"): 22.0, ("c", "p2"): 23.0}
    ratios = win_ratios(scores)
    assert ratios == pytest.approx({"a": 0.25, "b": 0.25, "c": 0.5})
    assert sum(ratios.values()) == pytest.approx(1.0)


def test_a_missing_pair_is_refused():
    scores = table(COLOR_WINNERS)
    del scores[("magic3d", "prompt 3")]
    with pytest.raises(MorphError, match="'magic3d' has no mesh for prompt 'prompt 3'"):
        win_ratios(scores)


def test_summary_has_means_and_win_ratios_per_kind():
    rows = [{"method": m, "prompt": p, "color": s, "shape": 50.0 - s} for (m, p), s in table(COLOR_WINNERS).items()]
    summary = {row["method"]: row for row in summarise_methods(rows)}
    assert summary["ours"]["win_ratio_color"] == pytest.approx(5 / 6)
    assert summary["ours"]["prompts"] == 6
    # shape = 50 - color: the lowest colour score wins shape, and dreamfusion has it for every prompt
    assert summary["dreamfusion"]["win_ratio_shape"] == pytest.approx(1.0)
    assert summary["mvdream"]["mean_color"] == pytest.approx((5 * 22.0 + 30.0) / 6)


def test_csv_and_json_tables_read_alike_with_paths_relative_to_the_table(tmp_path):
    (tmp_path / "tables").mkdir()
    csv_path = tmp_path / "tables" / "compare.csv"
    csv_path.write_text("method,prompt,path\nours,a cat,../runs/cat\nmvdream,a cat,meshes/cat.glb\n")
    json_path = tmp_path / "tables" / "compare.json"
    json_path.write_text(json.dumps([{"method": "ours", "prompt": "a cat", "path": "../runs/cat"},
                                     {"method": "mvdream", "prompt": "a cat", "path": "meshes/cat.glb"}]))
    from_csv, from_json = read_comparison_table(csv_path), read_comparison_table(json_path)
    assert from_csv == from_json
    assert from_csv[0].path == (tmp_path / "runs" / "cat").resolve()
    assert from_csv[1].path == (tmp_path / "tables" / "meshes" / "cat.glb").resolve()


@pytest.mark.parametrize("text, message", [
    ("method,path\nours,x\n", r"compare.csv:1: the header \[.method., .path.\] has no 'prompt' column"),
    ("method,prompt,path\nours,a cat,x\nours,a cat,y\n", "more than one mesh"),
    ("method,prompt,path\nours,,x\n", "compare.csv:2: empty prompt"),
])
def test_bad_tables_are_refused_with_the_reason(tmp_path, text, message):
    path = tmp_path / "compare.csv"
    path.write_text(text)
    with pytest.raises(MorphError, match=message):
        read_comparison_table(path)
