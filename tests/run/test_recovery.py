"""Recovery: fitting a prior to renders of a known shape and texture finds the shape again.

The proof that gradients flow from pixels through shading, barycentrics and silhouettes to the
coefficients: the reconstruction objective starts at the mean shape and must end near the true
one. The numbers (vertex error in mm, coefficient error) are printed and recorded as test
properties (``pytest -s`` or ``--junitxml``).
"""

from __future__ import annotations

import pytest
import torch

from morph.config import create_plugin
from morph.run import resolve_config
from morph.render.cameras import orbit_cameras
from morph.render.pipeline import TextureAlbedo
from morph.run.engine import run
from morph.run.folder import load_run
from morph.run.reconstruction import write_reference
from morph.testing.tiny_prior import tiny_textures
from morph_renderers.torch_raster import TorchRenderer

from .conftest import SMALL_BODY, TINY_RUN

# four views around the object, two from above and two from below the equator
CAMERAS = dict(azimuth_deg=[0.0, 90.0, 180.0, 270.0], elevation_deg=[25.0, -10.0, 25.0, -10.0], fov_deg=40.0,
               distance=1.6)
CASES = {
    # prior overrides, truth as a fraction of the box per component, resolution, steps, lr of z,
    # largest mean vertex error accepted (mm)
    "tiny": ((), [0.5, -0.67, 0.4, -0.5], 48, 40, 0.1, 6.0),
    "body": (SMALL_BODY, [0.5, -0.5, 0.5, -0.5, 0.3, -0.3, 0.3, -0.3], 64, 60, 0.05, 12.0),
}


def _truth(prior, fractions) -> torch.Tensor:
    lower, upper = prior.bounds
    fractions = torch.tensor(fractions)
    return torch.where(fractions > 0, fractions * upper, -fractions * lower)


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_reconstruction_recovers_a_known_shape(case, tmp_path, request, record_property):
    overrides, fractions, resolution, steps, lr, limit = CASES[case]
    if case == "body":
        request.getfixturevalue("body_available")
    config = resolve_config(overrides=[*TINY_RUN, *overrides, f"run.output={tmp_path / 'fit'}",
                                       "run.objective=reconstruction", f"run.reference={tmp_path / 'reference'}",
                                       "run.prompt=''", f"optim.iterations={steps}", f"optim.lr_coefficients={lr}",
                                       "appearance.levels=8", "run.texture_resolution=64"])
    prior = create_plugin(config, "geometry")
    truth = _truth(prior, fractions)
    albedo = TextureAlbedo.from_topology(prior.topology, tiny_textures(prior.topology))
    write_reference(tmp_path / "reference", prior, truth, orbit_cameras(**CAMERAS), TorchRenderer(), resolution,
                    albedo=albedo)
    fitted = load_run(run(config, progress=False)).coefficients
    with torch.no_grad():
        verts_true = prior.vertices(truth[None])[0]
        error_mm = (prior.vertices(fitted[None])[0] - verts_true).norm(dim=-1) * 1000
        start_mm = (prior.vertices(torch.zeros_like(truth)[None])[0] - verts_true).norm(dim=-1) * 1000
    box = prior.bounds[1] - prior.bounds[0]
    coefficient_error = (fitted - truth).abs()
    facts = {"mean_vertex_error_mm": float(error_mm.mean()), "max_vertex_error_mm": float(error_mm.max()),
             "mean_vertex_error_at_start_mm": float(start_mm.mean()),
             "max_coefficient_error": float(coefficient_error.max()),
             "max_coefficient_error_box_fraction": float((coefficient_error / box).max())}
    for key, value in facts.items():
        record_property(key, round(value, 4))
    print(f"\nrecovery[{case}]: {facts}")
    assert facts["mean_vertex_error_mm"] < limit
    assert facts["mean_vertex_error_mm"] < 0.1 * facts["mean_vertex_error_at_start_mm"]
