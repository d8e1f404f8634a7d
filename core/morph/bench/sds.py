"""``morph bench sds``: one score-distillation step (render-sized input -> loss -> backward) per prior.

Every installed in-tree prior (sd15, lora, mvdream) runs on the tiny models of
``morph dev tiny-models``, plus the core's ``FakeDiffusionPrior``; the step is
``score_distillation`` on 4 views at 64 px followed by ``loss.backward()``. Where CUDA exists, one
full-size MVDream step (random weights, 867.57 M-parameter UNet, 4 views, fp16, renders of
64 px upsampled to 256) is timed too, with its peak CUDA memory.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from .timing import measure_ms

__all__ = ["run"]

_VIEWS = 4
_RENDER_SIZE = 64


def _step(prior, config, generator):
    """A closure running one SDS step with backward into the renders."""
    import torch

    from ..sds import score_distillation
    from ..testing.diffusion import orbit_views

    device = getattr(prior, "device", torch.device("cpu"))
    # A short negative prompt: the tiny models tokenize bytes, so the default one would exceed 77 tokens.
    embedding = prior.encode_prompt("an old sea captain", "blurry, low quality")
    cameras = orbit_views(_VIEWS).to(device)
    rgb = torch.rand(_VIEWS, 3, _RENDER_SIZE, _RENDER_SIZE, device=device, requires_grad=True)

    def step() -> None:
        result = score_distillation(prior, rgb, embedding, cameras, 8000, config, generator)
        result.loss.backward()
        rgb.grad = None

    return step


def _tiny_priors(root: Path):
    """(name, prior) for the fake prior and each diffusers prior on the tiny models."""
    from ..registry import get_plugin_class
    from ..testing.fakes import FakeDiffusionPrior

    yield "fake", FakeDiffusionPrior(FakeDiffusionPrior.Config(num_views=_VIEWS))
    from morph_diffusion.tiny import write_tiny_models

    models = write_tiny_models(root / "tiny")
    for name, overrides in models.overrides().items():
        cls = get_plugin_class("diffusion", name)
        yield name, cls(cls.Config(**overrides))


def _full_size_mvdream(repeats: int) -> dict:
    import torch

    from ..registry import get_plugin_class
    from ..sds import SDSConfig
    from morph_diffusion.tiny import random_mvdream_modules

    cls = get_plugin_class("diffusion", "mvdream")
    prior = cls.from_modules(*random_mvdream_modules(full_size=True, device="cuda"), device="cuda", dtype="fp16")
    parameters = sum(p.numel() for p in prior.unet.parameters())
    step = _step(prior, SDSConfig(), torch.Generator("cuda").manual_seed(0))
    step()
    torch.cuda.synchronize()
    torch.cuda.reset_peak_memory_stats()
    timing = measure_ms(step, repeats=repeats, warmup=1)
    return {"step": timing, "unet_parameters_M": round(parameters / 1e6, 2),
            "peak_memory_GiB": round(torch.cuda.max_memory_allocated() / 2**30, 3),
            "gpu": torch.cuda.get_device_name(), "views": _VIEWS, "dtype": "fp16",
            "render_px": _RENDER_SIZE, "model_px": prior.resolution}


def run(quick: bool = False) -> dict:
    import torch

    from ..sds import SDSConfig

    repeats = 3 if quick else 10
    results: dict = {"views": _VIEWS, "render_px": _RENDER_SIZE, "tiny": {}}
    config = SDSConfig()
    try:
        import morph_diffusion.tiny  # noqa: F401 - the diffusers priors live in the plugin
    except ImportError:
        results["skipped"] = "morph-diffusion is not installed: only the fake prior is timed"
    with tempfile.TemporaryDirectory(prefix="morph-bench-sds-") as tmp:
        try:
            for name, prior in _tiny_priors(Path(tmp)):
                generator = torch.Generator(getattr(prior, "device", "cpu")).manual_seed(0)
                timing = measure_ms(_step(prior, config, generator), repeats=repeats, warmup=2)
                results["tiny"][name] = {**timing, "device": str(getattr(prior, "device", "cpu"))}
        except ImportError:
            pass
    if torch.cuda.is_available() and "skipped" not in results:
        results["mvdream_full_size"] = _full_size_mvdream(repeats=3 if quick else 5)
    else:
        results["mvdream_full_size"] = "no CUDA device" if not torch.cuda.is_available() else "plugin missing"
    return results
