"""``morph bench checks``: does the GPU path compute what the CPU path computes?

* ``rasterizer``: the torch rasterizer on CUDA against the same rasterizer on the CPU (4 views
  at 256² of the bench mesh, back-face culling on): the fraction of pixels with the same
  triangle id and the largest depth difference where they agree. On the CPU: moderngl against
  the torch rasterizer (the cross-check the tests also make).
* ``moderngl``: the OpenGL renderer string of moderngl's EGL context (``GL_RENDERER``): NVIDIA's
  driver on a GPU machine, Mesa's ``llvmpipe`` where EGL falls back to the CPU.
* ``hash_grid``: :func:`morph.render.hashgrid_check.hashgrid_agreement` — the encoding's fused
  kernel on this device (numba on the CPU, Triton on CUDA) against torch ops on random points.
* ``field``: the whole albedo field (encoding + MLP) with each backend the encoding accepts here
  (``"auto"`` and the named kernels) against ``backend="torch"`` (plain torch ops, the
  reference) on the covered pixels of the bench frame: forward values and the table / MLP
  gradients.

Each part records an ``error`` string instead of failing the suite.
"""

from __future__ import annotations

__all__ = ["run"]

SIZE = 256
TOLERANCE = 1e-4  # float32 kernels summing in a different order agree to about 1e-6 relative


def _part(fn) -> dict:
    try:
        return fn()
    except Exception as exc:  # a missing library or driver is a result here, not a crash
        return {"error": f"{type(exc).__name__}: {exc}"[:1000]}


def _clip(verts, cameras, device: str):
    from ..render.cameras import normalization, normalize_vertices, project_to_clip

    verts = verts.to(device)
    center, scale = normalization(verts)
    return project_to_clip(normalize_vertices(verts, center, scale), cameras.to(device).world_to_clip)


def _agreement(ours, theirs) -> dict:
    same = ours.triangle_id.cpu() == theirs.triangle_id.cpu()
    covered = (ours.triangle_id.cpu() >= 0) | (theirs.triangle_id.cpu() >= 0)
    both = same & (ours.triangle_id.cpu() >= 0)
    depth = (ours.depth.cpu() - theirs.depth.cpu()).abs()[both]
    return {"same_triangle_fraction": round(float(same.float().mean()), 6),
            "same_triangle_fraction_of_covered": round(float(same[covered].float().mean()), 6)
            if bool(covered.any()) else None,
            "max_depth_difference": float(depth.max()) if depth.numel() else 0.0,
            "pixels": int(same.numel()), "covered_pixels": int(covered.sum()),
            "dtype": str(ours.depth.dtype).replace("torch.", "")}


def _renderer(name: str):
    from ..config import default_plugin

    return default_plugin("renderer", name)


def _rasterizer(device: str, verts, topology, cameras) -> dict:
    torch_renderer = _renderer("torch")
    triangles = topology.triangles
    reference = torch_renderer.rasterize(_clip(verts, cameras, "cpu"), triangles, (SIZE, SIZE), cull_backfaces=True)
    if device == "cuda":
        ours = torch_renderer.rasterize(_clip(verts, cameras, "cuda"), triangles.cuda(), (SIZE, SIZE),
                                        cull_backfaces=True)
        return {"compared": "torch renderer on cuda vs on cpu", **_agreement(ours, reference)}
    gl = _renderer("moderngl")
    ours = gl.rasterize(_clip(verts, cameras, "cpu"), triangles, (SIZE, SIZE), cull_backfaces=True)
    return {"compared": "moderngl vs torch renderer on cpu", **_agreement(ours, reference)}


def _moderngl(verts, topology, cameras) -> dict:
    gl = _renderer("moderngl")
    gl.rasterize(_clip(verts, cameras, "cpu"), topology.triangles, (64, 64), cull_backfaces=True)
    name = str(getattr(gl, "gl_renderer", "unknown"))
    return {"gl_renderer": name, "nvidia": "nvidia" in name.lower(), "software": "llvmpipe" in name.lower()}


def _field_outputs(field, points, weights) -> tuple:
    """(forward [P, 3], {parameter: gradient}) of ``field`` on ``points`` for loss Σ out · weights."""
    field.zero_grad(set_to_none=True)
    out = field(points)
    (out * weights).sum().backward()
    return out.detach(), {key: p.grad.detach() for key, p in field.named_parameters() if p.grad is not None}


def _relative(a, b) -> float:
    return float((a - b).abs().max() / b.abs().max().clamp_min(1e-30))


def _field(device: str, verts, topology, cameras) -> dict:
    """Each hash-grid backend the encoding accepts here ("auto" and any named one, e.g. a Triton
    kernel) against ``backend="torch"``: forward values and gradients, relative max differences."""
    import torch

    from ..render.cameras import normalize_vertices
    from ..render.field import AlbedoField
    from ..render.interpolate import interpolate
    from ..render.pipeline import render_views
    from .render import _backend_name

    with torch.no_grad():
        views = render_views(verts, topology, cameras, _renderer("torch"), (SIZE, SIZE), cull_backfaces=True)
        points = interpolate(normalize_vertices(verts, views.object_center, views.object_scale), views.fragments)
    points = points.to(device)
    torch.manual_seed(0)
    reference = AlbedoField().to(device)
    with torch.no_grad():  # non-trivial table values: the initial ±1e-4 would hide index errors
        reference.encoding.table.uniform_(-1.0, 1.0)
    reference.encoding.backend = "torch"
    weights = torch.randn(points.shape[0], 3, generator=torch.Generator().manual_seed(1)).to(device)
    out_ref, grads_ref = _field_outputs(reference, points, weights)
    report: dict = {"points": int(points.shape[0]), "device": device, "tolerance": TOLERANCE, "backends": {}}
    # the named kernels of this device (Triton under TRITON_INTERPRET=1 on the CPU would take minutes)
    for backend in ("auto", "triton") if device == "cuda" else ("auto", "numba"):
        try:
            field = AlbedoField().to(device)
            field.load_state_dict(reference.state_dict())
            field.encoding.backend = backend
            resolved = _backend_name(field.encoding, points)
            if backend != "auto" and resolved == "torch":
                continue  # not a kernel of its own here
            out, grads = _field_outputs(field, points, weights)
        except Exception as exc:  # a backend this build or device does not have
            if backend == "auto":
                report["backends"][backend] = {"error": f"{type(exc).__name__}: {exc}"[:500]}
            continue
        part = {"runs": resolved, "forward_max_relative_difference": _relative(out, out_ref),
                "gradient_max_relative_difference": {key: _relative(grads[key], grads_ref[key])
                                                     for key in grads_ref if key in grads}}
        worst = max([part["forward_max_relative_difference"], *part["gradient_max_relative_difference"].values()])
        part["agrees"] = worst <= TOLERANCE
        report["backends"][backend] = part
    report["agrees"] = all(part.get("agrees", False) for part in report["backends"].values())
    return report


def run(quick: bool = False, device: str = "cpu", options: dict | None = None) -> dict:
    from .render import bench_cameras, bench_mesh

    verts, topology, mesh_name = bench_mesh()
    cameras = bench_cameras()
    return {"mesh": mesh_name, "size": SIZE, "views": 4, "device": device,
            "rasterizer": _part(lambda: _rasterizer(device, verts, topology, cameras)),
            "moderngl": _part(lambda: _moderngl(verts, topology, cameras)),
            "hash_grid": _part(lambda: _hash_grid(device)),
            "field": _part(lambda: _field(device, verts, topology, cameras))}


def _hash_grid(device: str) -> dict:
    """The hash-grid module's own kernel-vs-torch check (the encoding alone, random points)."""
    from ..render.hashgrid_check import hashgrid_agreement

    return hashgrid_agreement(device)
