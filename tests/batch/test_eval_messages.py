"""`morph eval` runs its prompts through the batch driver: what it prints is about `morph eval`
(its Ctrl-C advice names it; its repeated-prompt warning is one `warning:` line, not Python's
``UserWarning`` with a source path)."""

from __future__ import annotations

import warnings

import pytest

from morph.batch import run_batch
from morph.errors import ConfigError, EvaluationError
from morph.hooks import get_plugin_manager, hookimpl
from morph.scoring.evaluate import run_evaluation
from tests.cli.helpers import one_line


class _CtrlCAtStep1:
    @hookimpl
    def morph_on_step(self, step, record):
        if step == 1:
            raise KeyboardInterrupt


def test_ctrl_c_in_an_evaluation_says_to_run_morph_eval_again(tmp_path, tiny_resolve, capsys):
    prompts = tmp_path / "prompts.txt"
    prompts.write_text("a knight\n")
    plugin = _CtrlCAtStep1()
    get_plugin_manager().register(plugin)
    try:
        with pytest.raises(KeyboardInterrupt):
            run_batch(prompts, tmp_path / "eval" / "runs", resolve=tiny_resolve, progress=False,
                      contact_sheet=False, command="morph eval")
    finally:
        get_plugin_manager().unregister(plugin)
    err = one_line(capsys.readouterr().err)
    assert "Continue with: the same `morph eval` command again (finished rows are kept)" in err
    assert "morph batch" not in err


def test_an_evaluations_repeated_prompts_are_one_warning_line_through_its_printer(tmp_path):
    prompts = tmp_path / "prompts.csv"
    prompts.write_text("prompt,seed\na knight,7\na cat,1\na knight,7\n")
    shown = []

    def resolve(dotlist):  # every row refused: the warning comes before any row is run
        raise ConfigError("not run in this test")

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a Python warning would fail the test
        with pytest.raises(EvaluationError):
            run_evaluation(prompts, tmp_path / "eval", [], metric=None, renderer=None, resolve=resolve,
                           progress=False, warn=shown.append)
    assert shown == [f"{prompts}: lines 2, 4 repeat the prompt 'a knight' with the same settings; they get the same "
                     f"seed 7 and make the same asset — give each row a different seed or remove the copies"]
