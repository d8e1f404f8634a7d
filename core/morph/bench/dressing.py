"""``morph bench dressing``: what wearing layers (issue #30) costs per optimisation step, bare vs dressed in one run.

For each prior — the tiny test house wearing its apron and cap (:mod:`morph.testing.tiny_layers`,
always), and the body prior wearing a suit, shoes and hair (``--option wear=NAME,NAME,…``, default
:data:`BODY_WEAR`) when the body plugin and MakeHuman's assets are on this machine — the bare prior
and the same prior dressed (:class:`~morph.layers.DressedPrior`) are timed side by side:

* ``vertices_fwd_bwd``: box activation -> ``prior.vertices`` -> a weighted sum -> backward to z, at
  batch 1 (the step's shape part; for the dressed prior it includes every layer's fit);
* ``render_fwd_bwd``: the step's differentiable frame, :func:`~morph.render.pipeline.render_views`
  of 4 orbit views at the run's render side (``schedule.high_resolution``'s default, 256 px) with
  the albedo field a run builds (one per part for the dressed prior: ``appearance.per_part``), forward and
  backward to the vertices and the field, back-face culling as in a run;
* ``ratio`` dressed / bare for both, and ``overhead_ms``: what dressing adds to those two stages of a
  step (the diffusion prior's share of a step, which dressing does not change, is not in it);
* ``memory``: the bytes the dressed prior adds — its :class:`~morph.layers.fit.LayerFit` buffers
  (``layer_fit_bytes``), its skin clearances' and skin tucks' candidate tables (``clearance_bytes``,
  :mod:`morph.layers.clearance`; ``tuck_bytes``, :mod:`morph.layers.tuck`) and its merged topology less the
  bare one (``topology_added_bytes``); ``albedo_field_bytes``: the albedo field's parameters, bare and
  dressed (a field per part).

Milliseconds are the lowest of ``repeats`` runs (as ``morph bench render``); both sides run in the
same process one after the other, so a busy machine slows both alike and the ratios stay comparable.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import fields, is_dataclass

from .timing import measure_ms

#: the body's outfit: one suit, one pair of shoes, one hair (MakeHuman system assets, ``morph assets list``)
BODY_WEAR = ("male_casualsuit04", "shoes03", "short02")
#: views per step, as a run's default (``camera.num_views``)
VIEWS = 4


def tensor_bytes(value) -> int:
    """Bytes of every tensor in ``value`` (a tensor, a dataclass, a mapping, a sequence; others count 0)."""
    import torch

    if isinstance(value, torch.Tensor):
        return value.numel() * value.element_size()
    if is_dataclass(value) and not isinstance(value, type):
        return sum(tensor_bytes(getattr(value, field.name)) for field in fields(value))
    if isinstance(value, dict):
        return sum(tensor_bytes(item) for item in value.values())
    if isinstance(value, (list, tuple)):
        return sum(tensor_bytes(item) for item in value)
    return 0


def dressing_memory(bare, dressed) -> dict:
    """Bytes the dressed prior adds to ``bare``: its layer fits' buffers and its topology's growth."""
    fit_bytes = sum(tensor_bytes(buffer) for fit in dressed.layer_fits for buffer in fit.buffers())
    clearance_bytes = sum(tensor_bytes(buffer) for clearance in getattr(dressed, "clearances", ())
                          if clearance is not None for buffer in clearance.buffers())
    tuck = getattr(dressed, "skin_tuck", None)
    tuck_bytes = sum(tensor_bytes(buffer) for buffer in tuck.buffers()) if tuck is not None else 0
    merged, own = tensor_bytes(dressed.topology), tensor_bytes(bare.topology)
    return {"layer_fit_bytes": fit_bytes, "clearance_bytes": clearance_bytes, "tuck_bytes": tuck_bytes,
            "topology_bytes": merged, "bare_topology_bytes": own, "topology_added_bytes": merged - own,
            "added_bytes": fit_bytes + clearance_bytes + tuck_bytes + merged - own}


def _vertices_fwd_bwd(prior, repeats: int, device: str) -> float:
    import torch

    from ..prior.box import box_activation, z_init

    lower, upper = (bound.to(device) for bound in prior.bounds)
    z = z_init(lower, upper).unsqueeze(0).requires_grad_(True)
    weights = torch.randn(1, prior.topology.num_vertices, 3, generator=torch.Generator().manual_seed(0)).to(device)

    def step() -> None:
        (prior.vertices(box_activation(z, lower, upper)) * weights).sum().backward()
        z.grad = None

    return measure_ms(step, repeats=repeats, warmup=3)["min_ms"]


def _albedo_field(prior):
    """The albedo field a run of ``prior`` optimises at the defaults: one per part when it is dressed
    (``appearance.per_part``, :mod:`morph.render.part_field`)."""
    from ..render.field import AlbedoField
    from ..render.part_field import PartAlbedoField

    wear = tuple(getattr(prior, "wear", ()) or ())
    return PartAlbedoField((prior.inner.name, *wear)) if wear else AlbedoField()


def _field_bytes(prior) -> int:
    """Bytes of the albedo field's parameters (AdamW keeps two more copies of each in a run)."""
    return sum(p.numel() * p.element_size() for p in _albedo_field(prior).parameters())


def _render_fwd_bwd(prior, renderer, resolution: int, repeats: int, device: str) -> float:
    import torch

    from ..render.pipeline import render_views
    from .render import bench_cameras

    with torch.no_grad():
        verts = prior.vertices(torch.zeros(1, prior.num_coefficients, device=prior.bounds[0].device))[0]
    verts = verts.to(device)
    cameras = bench_cameras().to(device)
    field = _albedo_field(prior).to(device)

    def frame() -> None:
        field.zero_grad(set_to_none=True)
        shape = verts.clone().requires_grad_(True)
        views = render_views(shape, prior.topology, cameras, renderer, (resolution, resolution), albedo=field,
                             background=0.5, cull_backfaces=True)
        (views.rgb.mean() + views.alpha.mean()).backward()

    return measure_ms(frame, repeats=repeats, warmup=1)["min_ms"]


def compare(bare, dressed, renderer, resolution: int, repeats: int, device: str) -> dict:
    """The bare and the dressed prior timed side by side (module doc), with the memory dressing adds."""
    vertices = {"bare_ms": _vertices_fwd_bwd(bare, repeats, device),
                "dressed_ms": _vertices_fwd_bwd(dressed, repeats, device)}
    render = {"bare_ms": _render_fwd_bwd(bare, renderer, resolution, repeats, device),
              "dressed_ms": _render_fwd_bwd(dressed, renderer, resolution, repeats, device)}
    for part in (vertices, render):
        part["ratio"] = round(part["dressed_ms"] / part["bare_ms"], 3) if part["bare_ms"] > 0 else None
    bare_step = vertices["bare_ms"] + render["bare_ms"]
    overhead = vertices["dressed_ms"] + render["dressed_ms"] - bare_step
    return {"wear": list(dressed.wear), "body_vertices": int(bare.topology.num_vertices),
            "layer_vertices": int(dressed.num_layer_vertices), "bare_triangles": int(bare.topology.num_triangles),
            "dressed_triangles": int(dressed.topology.num_triangles),
            "vertices_fwd_bwd": vertices, "render_fwd_bwd": render, "overhead_ms": round(overhead, 3),
            "overhead_share_of_prior_and_render": round(overhead / bare_step, 3) if bare_step > 0 else None,
            "memory": dressing_memory(bare, dressed),
            "albedo_field_bytes": {"bare": _field_bytes(bare), "dressed": _field_bytes(dressed)}}


def _tiny(renderer, resolution: int, repeats: int, device: str) -> dict:
    from ..config.wear import DEFAULT_CLEARANCE_M
    from ..layers import WORLD_FRAME, DressedPrior, read_binding
    from ..testing.tiny_layers import TINY_LAYERS, write_tiny_layers
    from ..testing.tiny_prior import TinyPrior

    with tempfile.TemporaryDirectory(prefix="morph-bench-dressing-") as folder:
        paths = write_tiny_layers(folder)
        bare = TinyPrior()
        bare = bare.to(device) or bare
        # lifted off the skin, and the skin tucked under them, as a run does (a suit and a hat:
        # morph.layers.dressing.LIFTED_SLOTS)
        dressed = DressedPrior(bare, [read_binding(paths[name]) for name in TINY_LAYERS], WORLD_FRAME,
                               clearances=[DEFAULT_CLEARANCE_M] * len(TINY_LAYERS), tuck_skin=True).to(device)
    return compare(bare, dressed, renderer, resolution, repeats, device)


def _body(wear: list[str], renderer, resolution: int, repeats: int, device: str) -> dict:
    from ..config import default_plugin
    from ..errors import MorphError
    from ..layers import dress

    try:
        bare = default_plugin("geometry", "body")
        bare = bare.to(device) or bare
        dressed = dress(bare, wear)
        dressed = dressed.to(device) or dressed
    except (MorphError, ImportError, OSError) as error:  # no body plugin or no MakeHuman assets here
        return {"skipped": f"{type(error).__name__}: {str(error)[:300]}"}
    return compare(bare, dressed, renderer, resolution, repeats, device)


def run(quick: bool = False, device: str = "cpu", options: dict | None = None) -> dict:
    """Both priors (module doc); ``--option body=false`` leaves the body out, ``wear=…`` names its layers."""
    import torch

    from ..config import default_plugin
    from ..run.config import ScheduleConfig
    from .suites import option

    options = options or {}
    repeats = int(option(options, "repeats", 3 if quick else 10))
    resolution = int(option(options, "resolution", 64 if quick else ScheduleConfig().high_resolution))
    renderer = default_plugin("renderer", "torch")
    report = {"device": device, "views": VIEWS, "resolution": resolution, "repeats": repeats,
              "threads": torch.get_num_threads(), "load_average_1min": round(os.getloadavg()[0], 2),
              "tiny": _tiny(renderer, resolution, repeats, device)}
    if option(options, "body", True):
        wear = [name for name in str(option(options, "wear", ",".join(BODY_WEAR))).split(",") if name.strip()]
        report["body"] = _body(wear, renderer, resolution, repeats, device)
    else:
        report["body"] = {"skipped": "--option body=false"}
    return report
