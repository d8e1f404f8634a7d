"""Table 5.1 of ``morph eval`` from known per-view embeddings: Eq. 5.5 and the win ratio (ties shared)."""

from __future__ import annotations

import numpy as np
import pytest

from morph.scoring.report import evaluation_table, prompt_winners, report_markdown
from morph_metrics.formula import mv_clip

SIGMA = 100.0  # OpenAI CLIP's logit scale


def by_hand(views: np.ndarray, text: np.ndarray) -> float:
    """Eq. 5.3-5.5 written out: mean of the unnormalised view embeddings, both normalised, σ · dot."""
    mean = views.sum(axis=0) / len(views)
    return SIGMA * float(np.dot(mean / np.sqrt((mean ** 2).sum()), text / np.sqrt((text ** 2).sum())))


def test_scores_means_and_win_ratios_follow_eq_5_5_and_share_ties():
    rng = np.random.default_rng(4)
    text = {p: rng.normal(size=8) for p in ("p0", "p1", "p2")}
    embeddings = {}  # (system, prompt, kind) -> [4 views, 8]
    for system in ("dreamfusion", "mvdream", "morph"):
        for prompt in text:
            for kind in ("color", "shape"):
                embeddings[system, prompt, kind] = rng.normal(size=(4, 8)) * rng.uniform(0.5, 3.0, size=(4, 1))
    # p1, shape: morph and mvdream render identically -> the same score, a tie they share
    embeddings["mvdream", "p1", "shape"] = embeddings["morph", "p1", "shape"].copy()
    # and make that tie the best of p1's shapes: the two views point along the text
    embeddings["morph", "p1", "shape"][:] = text["p1"] * 2.0
    embeddings["mvdream", "p1", "shape"][:] = text["p1"] * 2.0

    scores = [{"system": system, "row": int(prompt[1]), "name": prompt, "prompt": prompt,
               **{kind: mv_clip(embeddings[system, prompt, kind], text[prompt], SIGMA) for kind in ("color", "shape")}}
              for system in ("dreamfusion", "mvdream", "morph") for prompt in text]
    for entry in scores:  # Eq. 5.5, as the metric computes it
        for kind in ("color", "shape"):
            assert entry[kind] == pytest.approx(by_hand(embeddings[entry["system"], entry["prompt"], kind],
                                                        text[entry["prompt"]]), rel=1e-12)
    # normalising each view before averaging is a different number (the order of Eq. 5.3-5.4 matters)
    views = embeddings["dreamfusion", "p0", "color"]
    unit_mean = (views / np.linalg.norm(views, axis=1, keepdims=True)).mean(0)
    assert scores[0]["color"] != pytest.approx(by_hand(unit_mean[None], text["p0"]), rel=1e-6)

    table = evaluation_table(scores, ["dreamfusion", "mvdream", "morph"])
    assert [row["system"] for row in table] == ["dreamfusion", "mvdream", "morph"]
    for row in table:
        mine = [s for s in scores if s["system"] == row["system"]]
        assert row["prompts"] == 3
        for kind in ("color", "shape"):
            assert row[f"mean_{kind}"] == pytest.approx(sum(s[kind] for s in mine) / 3, rel=1e-12)
    # win ratio by hand: per prompt, the best systems share one win; divided by the prompt count
    for kind in ("color", "shape"):
        wins = {"dreamfusion": 0.0, "mvdream": 0.0, "morph": 0.0}
        for prompt in text:
            here = {s["system"]: s[kind] for s in scores if s["prompt"] == prompt}
            best = [s for s, v in here.items() if v == max(here.values())]
            for system in best:
                wins[system] += 1 / len(best)
        assert {r["system"]: r[f"win_ratio_{kind}"] for r in table} == pytest.approx({s: w / 3 for s, w in wins.items()})
        assert sum(r[f"win_ratio_{kind}"] for r in table) == pytest.approx(1.0)
    p1_shapes = [s for s in scores if s["prompt"] == "p1"]
    assert prompt_winners(p1_shapes, "shape") == ["mvdream", "morph"]
    shape = {r["system"]: r["win_ratio_shape"] for r in table}
    assert shape["mvdream"] >= 0.5 / 3 and shape["morph"] >= 0.5 / 3  # each got half of p1


def test_table_5_1_numbers_reproduce_the_thesis_win_ratios():
    """Six prompts where "ours" wins five colour comparisons and MVDream one: 0.83 / 0.17 as in Table 5.1."""
    systems = ["dreamfusion", "magic3d", "mvdream", "ours"]
    winners = ["ours", "ours", "mvdream", "ours", "ours", "ours"]
    scores = [{"system": s, "row": i, "name": f"p{i}", "prompt": f"p{i}",
               "color": 30.0 if s == w else 20.0 + j, "shape": 21.0}
              for i, w in enumerate(winners) for j, s in enumerate(systems)]
    table = {r["system"]: r for r in evaluation_table(scores, systems)}
    assert table["ours"]["win_ratio_color"] == pytest.approx(5 / 6)
    assert table["mvdream"]["win_ratio_color"] == pytest.approx(1 / 6)
    assert all(r["win_ratio_shape"] == pytest.approx(0.25) for r in table.values())  # a four-way tie, shared
    protocol = {"prompts": 6, "prompt_set": "set.csv", "views": "orthographic", "size": 224, "metric": "mvclip",
                "metric_model": "m", "renderer": "torch"}
    prompts = [{"row": i, "prompt": f"p{i}", "seed": 0, "scores": [s for s in scores if s["row"] == i],
                "best_color": [w], "best_shape": systems, "grid": f"grids/{i}.png"} for i, w in enumerate(winners)]
    text = report_markdown(protocol, list(table.values()), prompts, [])
    assert "| ours | **" in text and "| **0.83** |" in text and "| 0.17 |" in text
    assert text.count("\n| 0 | p0 | 0 |") == 1 and "[png](grids/5.png)" in text
