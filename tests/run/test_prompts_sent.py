"""A run says, at its start and in run.json, the exact prompt and negative prompt it sent."""

from __future__ import annotations

import json

from morph.run.engine import run
from morph.run.prompts import DIRECTIONS, view_direction_index, view_prompt, wants_view_prompts

import torch


def test_the_run_prints_and_records_the_texts_it_sent(tmp_path, tiny_config, capsys):
    prompt = "a [bold]house[/bold] with {braces}"
    folder = run(tiny_config(tmp_path / "r", f"run.prompt='{prompt}'", "run.prompt_template='{prompt}, at dusk'",
                             "sds.negative_prompt='[red]blurry[/red]'", "optim.iterations=1"), progress=True)
    printed = capsys.readouterr().err
    assert f"prompt sent: {prompt}, at dusk" in printed  # literally: no rich markup eaten
    assert "negative prompt sent: [red]blurry[/red]" in printed
    manifest = json.loads((folder / "run.json").read_text())
    assert manifest["provenance"]["prompt_sent"] == f"{prompt}, at dusk"
    assert manifest["provenance"]["negative_prompt_sent"] == "[red]blurry[/red]"
    assert "view_prompts_sent" not in manifest["provenance"]  # the fake prior here scores 4 views at once


def test_view_directions_follow_threestudio_thresholds():
    azimuth = torch.tensor([0.0, 44.0, 46.0, 134.0, 136.0, 180.0, -170.0, -90.0, 30.0])
    elevation = torch.tensor([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 61.0])
    names = [DIRECTIONS[i] for i in view_direction_index(azimuth, elevation, 45.0, 45.0, 60.0).tolist()]
    assert names == ["front", "front", "side", "side", "back", "back", "back", "side", "overhead"]
    assert view_prompt("a knight", DIRECTIONS[2]) == "a knight, back view"


def test_view_prompts_are_on_for_single_view_priors_only_by_default():
    assert wants_view_prompts("auto", 1) and not wants_view_prompts("auto", 4)
    assert wants_view_prompts("true", 4) and not wants_view_prompts(False, 1)
