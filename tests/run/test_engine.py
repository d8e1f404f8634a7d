"""``morph.run.engine.run``: every output, the thesis optimiser, views per prior kind, folder rules."""

from __future__ import annotations

import json

import pytest
import torch
from omegaconf import OmegaConf

from morph.errors import CheckpointError, ConfigError, OutputExistsError
from morph.io.obj import read_obj
from morph.registry import register_plugin, unregister_plugin
from morph.owned_folder import MARKER_NAME
from morph.run.engine import run
from morph.run.folder import RUN_MARKER, load_run
from morph.run.session import build_session
from morph.run.steplog import read_log
from morph.testing.tiny_prior import TinyPrior

OUTPUTS = {"mesh.obj", "mesh.mtl", "mesh.glb", "mesh.usdc",
           *(f"textures/{kind}.{tile}.png" for kind in ("albedo", "orm", "roughness", "metalness") for tile in (1001, 1002)),
           "coefficients.json", "field.pt", "config.yaml", "plugins.lock.json", "turntable.png", RUN_MARKER,
           "log.jsonl", "preview/step_000002.png", "preview/step_000004.png", MARKER_NAME}


def _files(folder):
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}


def test_a_run_writes_every_output(tmp_path, tiny_config):
    folder = run(tiny_config(tmp_path / "house", "run.preview_every=2"), progress=False)
    assert _files(folder) == OUTPUTS  # the checkpoint is removed once the outputs are complete
    log = read_log(folder / "log.jsonl")
    assert [r["step"] for r in log] == list(range(4))
    assert [r["resolution"] for r in log] == [32, 32, 64, 64]
    for record in log:
        assert {"loss", "t", "grad_norm_uncond", "grad_norm_cond", "skipped"} <= set(record)
        assert record["skipped"] is False and record["grad_norm_cond"] > 0 and 20 <= record["t"] <= 980
    assert OmegaConf.load(folder / "config.yaml").optim.iterations == 4
    lock = json.loads((folder / "plugins.lock.json").read_text())
    assert lock["seed"] == 0 and lock["plugins"]["geometry"]["name"] == "tiny"
    obj = read_obj(folder / "mesh.obj")
    prior = TinyPrior()
    assert obj.polygon_sizes.tolist() == prior.topology.polygon_sizes.tolist()  # quads stay quads
    record = load_run(folder)
    assert record.prior_name == "tiny" and torch.isfinite(record.coefficients).all()


def test_optimiser_has_the_thesis_settings_and_starts_at_the_mean_shape(tmp_path, tiny_config):
    session = build_session(tiny_config(tmp_path / "x"))
    optimizer = session.state.optimizer
    assert session.state.group_learning_rates() == {"coefficients": 0.01, "field.encoding": 0.01,
                                                    "field.mlp": 0.001, "background.mlp": 0.001}
    for group in optimizer.param_groups:
        assert group["betas"] == (0.9, 0.99) and group["eps"] == 1e-15 and group["weight_decay"] == 0.01
    assert isinstance(optimizer, torch.optim.AdamW)
    assert torch.allclose(session.state.coefficients(), torch.zeros(1, 4), atol=1e-6)  # σ(z_init) = 0


def test_without_the_box_z_is_the_coefficients(tmp_path, tiny_config):
    session = build_session(tiny_config(tmp_path / "x", "optim.clip_box=false"))
    assert torch.equal(session.state.z, torch.zeros(1, 4))
    with torch.no_grad():
        session.state.z.fill_(5.0)  # far outside the box [−2, 3] etc.: nothing clamps it
    assert torch.equal(session.state.coefficients(), torch.full((1, 4), 5.0))


class TemplatedPrior(TinyPrior):
    name = "tiny-templated"
    prompt_template = "{prompt}, shaved head"


def test_the_prompt_goes_through_the_prior_template(tmp_path, tiny_config):
    register_plugin("geometry", TemplatedPrior)
    try:
        session = build_session(tiny_config(tmp_path / "x", "geometry.name=tiny-templated"))
    finally:
        unregister_plugin("geometry", TemplatedPrior.name)
    assert session.objective.embedding.prompt == "a small house, shaved head"


def test_one_view_prior_scores_four_independent_views(tmp_path, tiny_config):
    folder = run(tiny_config(tmp_path / "single", "diffusion.num_views=1", "optim.iterations=2"), progress=False)
    assert len(read_log(folder / "log.jsonl")) == 2


def test_views_must_fill_whole_multiview_groups(tmp_path, tiny_config):
    with pytest.raises(ConfigError, match="camera.num_views=4"):
        build_session(tiny_config(tmp_path / "x", "camera.num_views=3"))


def test_empty_prompt_is_refused(tmp_path, tiny_config):
    with pytest.raises(ConfigError, match="--prompt"):
        run(tiny_config(tmp_path / "x", "run.prompt=''"), progress=False)


def test_existing_folder_needs_overwrite_or_resume(tmp_path, tiny_config):
    config = tiny_config(tmp_path / "house", "optim.iterations=1")
    folder = run(config, progress=False)
    with pytest.raises(OutputExistsError, match="--overwrite"):
        run(config, progress=False)
    with pytest.raises(CheckpointError, match="finished run"):
        run(config, resume=True, progress=False)
    before = (folder / RUN_MARKER).stat().st_mtime_ns
    run(config, overwrite=True, progress=False)
    assert (folder / RUN_MARKER).stat().st_mtime_ns != before


def test_overwrite_never_deletes_foreign_files(tmp_path, tiny_config):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("precious")
    with pytest.raises(OutputExistsError, match="thesis.tex"):
        run(tiny_config(tmp_path / "mine"), overwrite=True, progress=False)
    assert (tmp_path / "mine" / "thesis.tex").read_text() == "precious"


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the message for machines without CUDA")
def test_cuda_without_a_gpu_names_the_fix(tmp_path, tiny_config):
    with pytest.raises(ConfigError, match="run.device=cpu"):
        build_session(tiny_config(tmp_path / "x", "run.device=cuda"))


@pytest.mark.parametrize("override, message", [("run.objective=dream", "sds, reconstruction"),
                                               ("run.deterministic=maybe", "auto, on, off")])
def test_bad_run_settings_are_named(tmp_path, tiny_config, override, message):
    with pytest.raises(ConfigError, match=message):
        run(tiny_config(tmp_path / "x", override), progress=False)


def test_a_log_cut_by_a_crash_reads_up_to_the_cut(tmp_path):
    (tmp_path / "log.jsonl").write_text('{"step": 0, "loss": 1.0}\n{"step": 1, "lo')
    assert read_log(tmp_path / "log.jsonl") == [{"step": 0, "loss": 1.0}]


def test_a_damaged_checkpoint_is_refused_with_the_fix(tmp_path, tiny_config):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="--overwrite"):
        run(tiny_config(tmp_path / "x"), resume=True, progress=False)


@pytest.mark.parametrize("renderer", ["torch", "moderngl"])
def test_every_installed_renderer_runs_the_engine(tmp_path, tiny_config, renderer):
    from morph.errors import PluginError, RendererUnavailableError

    try:
        folder = run(tiny_config(tmp_path / renderer, f"renderer.name={renderer}", "optim.iterations=2"),
                     progress=False)
    except (RendererUnavailableError, PluginError) as exc:
        pytest.skip(f"renderer {renderer} unavailable here: {exc}")
    assert len(read_log(folder / "log.jsonl")) == 2 and (folder / RUN_MARKER).is_file()


def test_a_t_rest_on_a_prior_without_a_humanoid_map_fails_before_the_first_step(tmp_path, tiny_config):
    config = tiny_config(tmp_path / "house", "export.rest_pose=T")
    with pytest.raises(ConfigError) as info:
        run(config, progress=False)
    assert str(info.value).startswith("export.rest_pose=T needs the arm and leg bones of prior 'tiny'")
    assert str(info.value).endswith("; use export.rest_pose=A")
    assert not (tmp_path / "house" / "log.jsonl").exists()  # refused before any optimisation
    with pytest.raises(ConfigError, match="'export.rest_pose' in command-line overrides takes one of A, T; the value "
                                          "given is 'Y'"):
        tiny_config(tmp_path / "x", "export.rest_pose=Y")
    assert str(tiny_config(tmp_path / "y").export.rest_pose) == "A"  # the rig's own rest stays the default
