"""Scoring meshes against prompts: run folders and other tools' mesh files, rendered alike, and method comparisons.

* :mod:`.score` — ``morph score``: :func:`load_scoring_input` reads a run folder or a mesh file,
  :func:`score_targets` renders each the same way and asks the metric plugin;
* other tools' mesh files (GLB, glTF, OBJ, PLY, STL, USD) are read by :func:`morph.io.mesh_file.load_mesh_file`;
* :mod:`.evaluate` — ``morph eval`` (the thesis' Table 5.1): :func:`run_evaluation` with
  :class:`EvaluationSettings`; :mod:`.report` and :mod:`.grid` write its report and picture grids;
* :mod:`.compare` — win ratios between methods (:func:`win_ratios`) from a comparison table;
* :mod:`.baselines`, :mod:`.targets` — finding other methods' meshes, reading prompt files.
"""

from __future__ import annotations

from ..lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    **{name: "morph.scoring.score" for name in ("load_scoring_input", "score_targets", "score_pair", "ScoreTarget")},
    **{name: "morph.scoring.evaluate" for name in ("run_evaluation", "EvaluationSettings", "EvaluationResult")},
    "win_ratios": "morph.scoring.compare", "read_comparison_table": "morph.scoring.compare",
    "report_markdown": "morph.scoring.report"})
