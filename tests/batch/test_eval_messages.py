"""`morph eval` runs its prompts through the batch driver: its repeated-prompt warning is one
`warning:` line through the command's printer, not Python's ``UserWarning`` with a source path.
(Its Ctrl-C advice naming `morph eval` is the Ctrl-C work's: tests/cli/test_interrupts.py there.)"""

from __future__ import annotations

import warnings

import pytest

from morph.errors import ConfigError, EvaluationError
from morph.scoring.evaluate import run_evaluation


def test_an_evaluations_repeated_prompts_are_one_warning_line_through_its_printer(tmp_path):
    prompts = tmp_path / "prompts.csv"
    prompts.write_text("prompt,seed\na knight,7\na cat,1\na knight,7\n")
    shown = []

    checked = []

    def resolve(dotlist, values):  # each row's config passes the check before the runs, then every run is refused
        checked.append((dotlist, values))
        if len(checked) <= 3:
            return None
        raise ConfigError("not run in this test")

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a Python warning would fail the test
        with pytest.raises(EvaluationError):
            run_evaluation(prompts, tmp_path / "eval", [], metric=None, renderer=None, resolve=resolve,
                           progress=False, warn=shown.append)
    assert shown == [f"{prompts}: lines 2, 4 repeat the prompt 'a knight' with the same settings; they get the same "
                     f"seed 7 and make the same asset — give each row a different seed or remove the copies"]
