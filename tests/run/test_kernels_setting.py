"""``run.kernels``: the one switch between the compiled kernels and the torch references, for a run."""

from __future__ import annotations

import pytest

from morph import kernels
from morph.errors import ConfigError
from morph.run.engine import run


@pytest.mark.parametrize("setting, reference", [("reference", True), ("auto", False)])
def test_every_step_runs_the_selected_implementations(tmp_path, tiny_config, setting, reference):
    seen = []

    def observe(session, steps_done, record):
        seen.append((kernels.reference_only(), kernels.resolve("lambertian_shading", "cpu", session.state.z.dtype)))

    run(tiny_config(tmp_path / "x", f"run.kernels={setting}"), progress=False, observers=[observe])
    compiled = "reference" if reference or not kernels.available("cpu") else "cpu"
    assert seen == [(reference, compiled)] * 4
    assert not kernels.reference_only()  # the switch ends with the run


def test_an_unknown_setting_is_refused_before_the_run_folder_exists(tmp_path, tiny_config):
    # the schema refuses it while the config resolves (run.kernels is an Enum), naming the choices
    with pytest.raises(ConfigError, match=r"^config key 'run.kernels' in command-line overrides takes one of auto, "
                                          r"reference; the value given is 'fast'; use e.g. run.kernels=auto$"):
        run(tiny_config(tmp_path / "x", "run.kernels=fast"), progress=False)
    assert not (tmp_path / "x").exists()
