"""``morph bench sds``: one score-distillation step (render-sized input -> loss -> backward).

The core's weight-free ``FakeDiffusionPrior`` on 4 views at 64 px: ``score_distillation``
followed by ``loss.backward()``, on the chosen device. The diffusers priors (tiny models, and
the full-size random-initialised MVDream) are benchmarked by morph-diffusion's own suites
(``diffusion``, ``recipe``), which reuse :func:`sds_step`.
"""

from __future__ import annotations

from .timing import measure_ms

__all__ = ["run", "sds_step", "VIEWS", "RENDER_SIZE"]

VIEWS = 4
RENDER_SIZE = 64


def sds_step(prior, config, generator, views: int = VIEWS, render_size: int = RENDER_SIZE):
    """A closure running one SDS step of ``prior`` with backward into random renders."""
    import torch

    from ..render.cameras import orbit_cameras
    from ..sds import score_distillation

    device = getattr(prior, "device", torch.device("cpu"))
    # A short negative prompt: the tiny models tokenize bytes, so the default one would exceed 77 tokens.
    embedding = prior.encode_prompt("an old sea captain", "blurry, low quality")
    azimuths = [i * 360.0 / views for i in range(views)]  # morph.testing.diffusion needs pytest: not here
    cameras = orbit_cameras(azimuths, 15.0, 40.0, 2.0, device) if int(prior.num_views) > 1 else None
    rgb = torch.rand(views, 3, render_size, render_size, device=device, requires_grad=True)

    def step() -> None:
        result = score_distillation(prior, rgb, embedding, cameras, 8000, config, generator)
        result.loss.backward()
        rgb.grad = None

    return step


def run(quick: bool = False, device: str = "cpu", options: dict | None = None) -> dict:
    import torch

    from ..sds import SDSConfig
    from ..testing.fakes import FakeDiffusionPrior

    repeats = 3 if quick else 10
    prior = FakeDiffusionPrior(FakeDiffusionPrior.Config(num_views=VIEWS, device=device))
    generator = torch.Generator(device).manual_seed(0)
    timing = measure_ms(sds_step(prior, SDSConfig(), generator), repeats=repeats, warmup=2)
    return {"views": VIEWS, "render_px": RENDER_SIZE,
            "fake": {**timing, "device": str(getattr(prior, "device", "cpu"))}}
