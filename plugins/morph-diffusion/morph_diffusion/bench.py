"""morph-diffusion's benchmark suites for ``morph bench`` (through the ``morph_bench_suites`` hook).

* ``diffusion``: one score-distillation step (4 views, renders of 64 px → loss → backward) of
  every prior of this plugin on the tiny random models of ``morph dev tiny-models``, and — on
  CUDA, or on the CPU with ``--option full_size_on_cpu=true`` — the full-size random-initialised
  MVDream (867.57 M-parameter UNet, SD VAE; fp16 on CUDA), with its peak CUDA memory.
* ``recipe``: the thesis recipe's step — the ``body`` prior, the torch rasterizer, 4 views, the
  albedo and background fields, full-size random-initialised MVDream (fp16 on CUDA) — at the
  schedule's low (64²) and high (256²) resolution, split into stages, and the projected time of
  the whole run (``schedule.low_resolution_steps`` steps at low resolution, the rest of
  ``optim.iterations`` at high: 500 + 6500 by default). On the CPU (about 4 minutes per fp32
  step on 2 threads) it runs only with ``--option recipe_on_cpu=true`` (one step per resolution).
* ``vae_precision``: the VAE encoder's forward + backward for 4 renders of 256 px (the SD VAE on
  CUDA, the tiny one on the CPU or with ``--option mvdream=tiny``; ``--option size=N`` px) in each
  ``diffusion.encoder_precision`` (fp32, autocast, model) with the prior in half precision:
  time, peak memory, and the render gradient against a float64 reference with the same noise,
  for an arriving latent gradient of ordinary size (N(0, 1)) and one far below fp16's range
  (1e-9 · N(0, 1)): relative L2 error and the fraction of entries that came out exactly zero.

Random weights make the loss meaningless (a step may even be skipped as non-finite); the cost
of a step does not depend on the weights' values.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

from morph import section_config
from morph.bench import BenchSuite, option
from morph.config import StrEnum
from morph.devices import resolve_device

from .precision import EncoderPrecision

__all__ = ["suites"]

#: issue 14's targets for the recipe on one H100: the whole 7000-step run, the peak GPU memory
TARGET_MINUTES, TARGET_PEAK_GIB = 5.0, 16.0
_NEGATIVE = "blurry, low quality"  # the tiny tokenizer encodes bytes: the default would exceed 77 tokens


def _full_size_prior(device: str, dtype: str, options: dict):
    """MVDream with random weights: full size, or tiny with ``--option mvdream=tiny`` (tests)."""
    from .mvdream import MVDreamPrior
    from .tiny import random_mvdream_modules

    full_size = option(options, "mvdream", "full") != "tiny"
    prior = MVDreamPrior.from_modules(*random_mvdream_modules(full_size=full_size, device=device), device=device,
                                      dtype=dtype)
    return prior, round(sum(p.numel() for p in prior.unet.parameters()) / 1e6, 2)


def _dtype(device: str, options: dict) -> str:
    return option(options, "dtype", "fp16" if device == "cuda" else "fp32")


def _peak_gib(device: str):
    import torch

    return round(torch.cuda.max_memory_allocated() / 2**30, 3) if device == "cuda" else None


def _reset_peak(device: str) -> None:
    import torch

    if device == "cuda":
        torch.cuda.synchronize()
        torch.cuda.reset_peak_memory_stats()


def _full_size_sds(device: str, options: dict, repeats: int) -> dict:
    import torch

    from morph.bench.sds import RENDER_SIZE, VIEWS, sds_step
    from morph.bench.timing import measure_ms
    from morph.sds import SDSConfig

    dtype = _dtype(device, options)
    prior, parameters = _full_size_prior(device, dtype, options)
    step = sds_step(prior, SDSConfig(), torch.Generator(device).manual_seed(0))
    step()
    _reset_peak(device)
    timing = measure_ms(step, repeats=repeats, warmup=1)
    return {"step": timing, "unet_parameters_M": parameters, "peak_memory_allocated_GiB": _peak_gib(device),
            "views": VIEWS, "dtype": dtype, "render_px": RENDER_SIZE, "model_px": prior.resolution}


def diffusion_suite(device: str, options: dict) -> dict:
    import torch

    from morph.bench.sds import RENDER_SIZE, VIEWS, sds_step
    from morph.bench.timing import measure_ms
    from morph.config import default_plugin
    from morph.sds import SDSConfig

    from .tiny import write_tiny_models

    quick = bool(options.get("quick"))
    repeats = 3 if quick else 10
    results: dict = {"views": VIEWS, "render_px": RENDER_SIZE, "device": device, "tiny": {}}
    with tempfile.TemporaryDirectory(prefix="morph-bench-diffusion-") as folder:
        models = write_tiny_models(Path(folder) / "tiny")
        for name, overrides in models.overrides().items():
            try:
                prior = default_plugin("diffusion", name, {**overrides, "device": device})
                generator = torch.Generator(device).manual_seed(0)
                timing = measure_ms(sds_step(prior, SDSConfig(), generator), repeats=repeats, warmup=2)
                results["tiny"][name] = {**timing, "device": str(prior.device)}
            except Exception as exc:  # one prior failing must not hide the others
                results["tiny"][name] = {"error": f"{type(exc).__name__}: {exc}"[:1000]}
    if device == "cuda" or option(options, "full_size_on_cpu", False):
        try:
            results["mvdream_full_size"] = _full_size_sds(device, options, repeats=3 if quick else 5)
        except Exception as exc:
            results["mvdream_full_size"] = {"error": f"{type(exc).__name__}: {exc}"[:1000]}
    else:
        results["mvdream_full_size"] = {"skipped": "on the CPU only with --option full_size_on_cpu=true "
                                                   "(minutes per step)"}
    return results


def recipe_suite(device: str, options: dict) -> dict:
    from morph.bench.run import bench_plugins

    if device == "cpu" and not option(options, "recipe_on_cpu", False):
        return {"skipped": "the full-size MVDream step takes about 4 minutes per fp32 step on a 2-thread CPU; "
                           "run it with --option recipe_on_cpu=true"}
    with bench_plugins():  # the TinyPrior stands in where the body prior cannot load
        return _recipe(device, options)


class ModelSize(StrEnum):
    """``diffusion.size`` of the random-weight MVDream (member name = value, as omegaconf writes it)."""

    full = "full"
    tiny = "tiny"


class RandomMVDream:
    """Plugin ``diffusion: mvdream-random`` (registered only while the recipe runs): an MVDream prior
    with random weights, ``size`` "full" (the real shapes) or "tiny", built without any file."""

    name = "mvdream-random"
    api_version = 1
    description = "MVDream with random weights, full size or tiny (benchmarks only)"
    num_views = 4

    @dataclass
    class Config:
        size: ModelSize = ModelSize.full  # full: 867.57 M-parameter UNet and SD VAE; tiny: the test models' shapes
        device: str = ""  # "" = cuda if available, else cpu
        dtype: str = "auto"  # auto = fp16 on CUDA, fp32 on CPU
        gradient_checkpointing: bool = False  # recompute the VAE encoder in backward: less memory
        encoder_precision: EncoderPrecision = EncoderPrecision.fp32  # VAE encoder: fp32, autocast (fp32 weights, half compute, scaled gradient), model

    def __new__(cls, config: "RandomMVDream.Config | None" = None):
        from .mvdream import MVDreamPrior
        from .tiny import random_mvdream_modules

        config = config or cls.Config()
        device = str(resolve_device(config.device))
        modules = random_mvdream_modules(full_size=config.size != "tiny", device=device)
        return MVDreamPrior.from_modules(*modules, device=device, dtype=config.dtype,
                                         gradient_checkpointing=config.gradient_checkpointing,
                                         encoder_precision=config.encoder_precision)


def _recipe(device: str, options: dict) -> dict:
    from morph import create_plugin
    from morph.bench.run import build_bench_session, geometry_session_overrides, measure_session
    from morph.registry import register_plugin

    quick = bool(options.get("quick"))
    repeats = option(options, "repeats", 1 if device == "cpu" else (3 if quick else 10))
    dtype = _dtype(device, options)
    size = "tiny" if option(options, "mvdream", "full") == "tiny" else "full"
    register_plugin("diffusion", RandomMVDream)  # bench_plugins() removes it afterwards
    overrides, prior_label = geometry_session_overrides(option(options, "geometry", "body"))
    checkpointing = option(options, "gradient_checkpointing", False)
    encoder_precision = option(options, "encoder_precision", "fp32")
    built: dict = {}

    def keep(config, section: str):  # the diffusion prior as built: a session's objective need not expose it
        built[section] = create_plugin(config, section)
        return built[section]

    session = build_bench_session([*overrides, "diffusion.name=mvdream-random", f"diffusion.size={size}",
                                   f"diffusion.dtype={dtype}", f"diffusion.gradient_checkpointing={checkpointing}",
                                   f"diffusion.encoder_precision={encoder_precision}",
                                   f"sds.negative_prompt={_NEGATIVE}"], device, plugin_factory=keep)
    diffusion = built["diffusion"]
    parameters = round(sum(p.numel() for p in diffusion.unet.parameters()) / 1e6, 2)
    schedule, total = section_config(session.config, "schedule"), session.optim.iterations
    low_steps = int(schedule.low_resolution_steps)
    results: dict = {"prior": prior_label,
                     "diffusion": f"mvdream, {'tiny' if size == 'tiny' else 'full size'}, random weights "
                                  f"({parameters} M UNet)",
                     "dtype": dtype, "gradient_checkpointing": checkpointing,
                     "encoder_precision": diffusion.encoder_precision,
                     "views": section_config(session.config, "camera").num_views, "device": device,
                     "repeats": repeats}
    plain = device != "cpu"  # on the CPU one timed step per resolution is all there is time for
    for label, first in ((f"{int(schedule.low_resolution)}px", 0), (f"{int(schedule.high_resolution)}px", low_steps)):
        _reset_peak(device)
        steps = list(range(first, first + repeats))
        results[label] = measure_session(session, steps, warmup=1 if plain else 0, plain=plain)
        results[label]["peak_memory_allocated_GiB"] = _peak_gib(device)
    low = results[f"{int(schedule.low_resolution)}px"]["step_ms"]
    high = results[f"{int(schedule.high_resolution)}px"]["step_ms"]
    seconds = (min(low_steps, total) * low + max(total - low_steps, 0) * high) / 1e3
    peaks = [results[label]["peak_memory_allocated_GiB"] for label in results if label.endswith("px")]
    results["projected_run"] = {"iterations": total, "low_resolution_steps": min(low_steps, total),
                                "seconds": round(seconds, 1), "minutes": round(seconds / 60, 2),
                                "target_minutes_h100": TARGET_MINUTES, "target_peak_memory_GiB": TARGET_PEAK_GIB,
                                "within_time_target": seconds / 60 <= TARGET_MINUTES,
                                "within_memory_target": None if None in peaks else max(peaks) <= TARGET_PEAK_GIB}
    return results


_PRECISION_SCALES = {"ordinary": 1.0, "below_fp16": 1e-9}


def _precision_prior(vae, encoder_precision: str, device: str, dtype: str):
    """An MVDream prior around ``vae`` (a deep copy) and the tiny UNet: only its encoder is measured."""
    import copy

    from .mvdream import MVDreamPrior
    from .tiny import random_mvdream_modules

    unet, _, tokenizer, text_encoder = random_mvdream_modules(full_size=False, device="cpu")
    return MVDreamPrior.from_modules(unet, copy.deepcopy(vae), tokenizer, text_encoder, device=device, dtype=dtype,
                                     encoder_precision=encoder_precision)


def _render_gradient(prior, rgb, upstream, seed: int = 0):
    import torch

    rgb = rgb.detach().clone().requires_grad_(True)
    torch.manual_seed(seed)
    latents = prior.encode_images(rgb)
    (latents.double() * upstream).sum().backward()
    return rgb.grad


def _float64_gradient(vae, rgb, upstream, seed: int = 0):
    """The same gradient through a float64 copy of the encoder, with the fp32 noise draw of encode_images."""
    import copy

    import torch

    vae = copy.deepcopy(vae).to(device=rgb.device, dtype=torch.float64)
    rgb = rgb.detach().double().requires_grad_(True)
    moments = vae.quant_conv(vae.encoder(rgb * 2.0 - 1.0))
    mean, logvar = moments.chunk(2, dim=1)
    torch.manual_seed(seed)
    noise = torch.randn(mean.shape, device=rgb.device, dtype=torch.float32).double()
    latents = (mean + torch.exp(0.5 * logvar.clamp(-30.0, 20.0)) * noise) * vae.config.scaling_factor
    (latents * upstream).sum().backward()
    return rgb.grad


def vae_precision_suite(device: str, options: dict) -> dict:
    import torch

    from morph.bench.timing import measure_ms

    from .tiny import random_mvdream_modules

    quick = bool(options.get("quick"))
    full_size = option(options, "mvdream", "full" if device == "cuda" else "tiny") != "tiny"
    dtype = option(options, "dtype", "fp16")
    size = option(options, "size", 256 if full_size else 64)  # render px, a multiple of 8
    _, vae, _, _ = random_mvdream_modules(full_size=full_size, device="cpu")
    generator = torch.Generator().manual_seed(0)
    rgb = torch.rand(4, 3, size, size, generator=generator).to(device)
    latent_shape = (4, int(vae.config.latent_channels), size // 8, size // 8)
    upstream = torch.randn(latent_shape, generator=generator, dtype=torch.float64).to(device)
    references = {name: _float64_gradient(vae, rgb, scale * upstream) for name, scale in _PRECISION_SCALES.items()}
    results: dict = {"vae": "SD VAE (full size)" if full_size else "tiny VAE", "renders": f"4 × {size}²",
                     "dtype": dtype, "device": device, "modes": {}}
    for mode in ("fp32", "autocast", "model"):
        try:
            prior = _precision_prior(vae, mode, device, dtype)
            part: dict = {}
            for name, scale in _PRECISION_SCALES.items():
                gradient = _render_gradient(prior, rgb, scale * upstream).double()
                reference = references[name]
                part[name] = {"relative_error": float((gradient - reference).norm() / reference.norm()),
                              "zero_fraction": float((gradient == 0).double().mean()),
                              "reference_max_abs": float(reference.abs().max())}
            _reset_peak(device)

            def step(prior=prior) -> None:
                _render_gradient(prior, rgb, upstream)
            part["forward_backward"] = measure_ms(step, repeats=3 if quick else 10, warmup=1)
            part["peak_memory_allocated_GiB"] = _peak_gib(device)
            if prior.gradient_scale is not None:
                part["gradient_scale_overflows"] = int(prior.gradient_scale.overflows)
            results["modes"][mode] = part
            del prior
        except Exception as exc:  # e.g. a half-precision kernel this device lacks
            results["modes"][mode] = {"error": f"{type(exc).__name__}: {exc}"[:1000]}
    timed = {mode: part["forward_backward"]["median_ms"] for mode, part in results["modes"].items()
             if "forward_backward" in part}
    if "fp32" in timed and "autocast" in timed:
        results["autocast_time_ratio_to_fp32"] = round(timed["autocast"] / timed["fp32"], 3)
    return results


_REQUIRES = (("diffusers", "diffusers"), ("transformers", "transformers"))


def suites() -> list[BenchSuite]:
    return [
        BenchSuite("diffusion", diffusion_suite, ("cpu", "cuda"),
                   "SDS step of each diffusers prior on tiny models; full-size MVDream on CUDA", _REQUIRES),
        BenchSuite("recipe", recipe_suite, ("cpu", "cuda"),
                   "the thesis recipe's step (body, full-size MVDream) and the projected 7000-step time", _REQUIRES),
        BenchSuite("vae_precision", vae_precision_suite, ("cpu", "cuda"),
                   "VAE encoder backward in fp32 / autocast + gradient scale / fp16: time and gradient error",
                   _REQUIRES),
    ]
