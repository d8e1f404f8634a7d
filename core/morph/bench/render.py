"""``morph bench render``: rasterizers, the differentiable frame and the albedo field.

4 views at 64² and 256² of the body prior (the ``body`` geometry plugin, when it loads) or else
the 25,600-triangle probe mesh; for each installed built-in renderer: rasterize alone and the
full differentiable frame forward + backward to the vertices (barycentrics, normals, shading,
silhouette antialiasing), then the hash-grid albedo field forward + backward over the covered
pixels of the 256² frame, and the torch / moderngl ratios measured in the same run. Back-face
culling is on, as in a run. With ``device="cuda"`` the torch renderer and the field run on the GPU.
"""

from __future__ import annotations

import os

TARGET_FRAME_256_MS = 60.0
TARGET_FIELD_MS = 40.0
RENDERERS = ("torch", "moderngl")


def _mesh():
    import torch

    from ..config import default_plugin
    from ..errors import MorphError
    from ..render.meshes import probe_mesh

    try:
        prior = default_plugin("geometry", "body")
        verts = prior.vertices(torch.zeros(1, prior.num_coefficients))[0].detach()
        return verts, prior.topology, "body prior"
    except (MorphError, ImportError, OSError) as error:
        verts, topology = probe_mesh()
        return verts, topology, f"probe mesh (body prior unavailable: {str(error)[:120]})"


def _renderers() -> dict:
    from ..config import default_plugin
    from ..errors import MorphError

    found = {}
    for name in RENDERERS:
        try:
            instance = default_plugin("renderer", name)
            getattr(instance, "gl_renderer", None)  # create the GL context now, not inside a timing
            found[name] = instance
        except Exception as error:  # e.g. no EGL on this machine: report it, time the others
            found[name] = f"{type(error).__name__}: {error}" if not isinstance(error, MorphError) else str(error)
    return found


def _bench_renderer(renderer, verts, topology, cameras, repeats: int, device: str) -> dict:
    from ..render.cameras import normalization, normalize_vertices, project_to_clip
    from ..render.pipeline import render_views
    from .timing import measure_ms

    verts = verts.to(device)
    triangles = topology.triangles.to(device)
    center, scale = normalization(verts)
    clip = project_to_clip(normalize_vertices(verts, center, scale), cameras.to(device).world_to_clip)
    result = {}
    for size in (64, 256):
        result[f"rasterize_{size}_ms"] = measure_ms(
            lambda size=size: renderer.rasterize(clip, triangles, (size, size), cull_backfaces=True), repeats)["min_ms"]

        def frame(size=size):
            shape = verts.clone().requires_grad_(True)
            views = render_views(shape, topology, cameras, renderer, (size, size), cull_backfaces=True)
            (views.rgb.mean() + views.alpha.mean()).backward()

        result[f"frame_fwd_bwd_{size}_ms"] = measure_ms(frame, repeats)["min_ms"]
    return result


def _backend_name(encoding, points) -> str:
    """Which hash-grid kernel ``backend="auto"`` runs for ``points`` (as the encoding reports it)."""
    for attribute in ("active_backend", "resolved_backend"):
        method = getattr(encoding, attribute, None)
        if callable(method):
            return str(method(points))
    use_fused = getattr(encoding, "_use_fused", None)
    if callable(use_fused):
        return ("numba" if points.device.type == "cpu" else "fused") if use_fused(points) else "torch"
    return "unknown"


def _bench_field(verts, topology, cameras, renderer, repeats: int, device: str) -> dict:
    import torch

    from ..render.cameras import normalize_vertices
    from ..render.field import AlbedoField
    from ..render.pipeline import render_views
    from ..render.interpolate import interpolate
    from .timing import measure_ms

    with torch.no_grad():
        views = render_views(verts.to(device), topology, cameras, renderer, (256, 256), cull_backfaces=True)
        verts_norm = normalize_vertices(verts.to(device), views.object_center, views.object_scale)
        points = interpolate(verts_norm, views.fragments)
    result = {"field_points": int(points.shape[0])}
    for key, backend in (("field_fwd_bwd_ms", "auto"), ("field_fwd_bwd_torch_ops_ms", "torch")):
        field = AlbedoField().to(device)
        field.encoding.backend = backend

        def step(field=field):
            field.zero_grad(set_to_none=True)
            field(points.detach().requires_grad_(True)).mean().backward()

        result[key] = measure_ms(step, repeats)["min_ms"]
        if backend == "auto":
            result["field_backend"] = _backend_name(field.encoding, points)
        if device != "cpu" or result["field_backend"] == "torch":
            break  # the torch formulation is what ran: no second number to add
    return result


def bench_mesh():
    """(verts [N, 3], topology, label): the body prior's mean shape, or the probe mesh."""
    return _mesh()


def bench_cameras():
    """The 4 orbit views every render benchmark uses (fov 40°, elevation 15°)."""
    import torch

    from ..render.cameras import ndc_focal, orbit_cameras

    fov = 40.0
    return orbit_cameras([0.0, 90.0, 180.0, 270.0], 15.0, fov, 0.5 * float(ndc_focal(torch.tensor(fov))) * 1.1)


def run(quick: bool = False, device: str = "cpu", options: dict | None = None) -> dict:
    """On the CPU: every installed renderer and the field, with ratios; on CUDA: the torch renderer
    and the field on the GPU (moderngl's device is EGL's, checked by the ``checks`` suite)."""
    import torch

    repeats = 3 if quick else 10
    verts, topology, mesh_name = _mesh()
    cameras = bench_cameras()
    report = {"mesh": mesh_name, "vertices": int(verts.shape[0]), "triangles": topology.num_triangles,
              "views": 4, "cull_backfaces": True, "threads": torch.get_num_threads(), "device": device,
              "load_average_1min": round(os.getloadavg()[0], 2),
              "target_frame_256_ms": TARGET_FRAME_256_MS, "target_field_ms": TARGET_FIELD_MS}
    renderers = _renderers()
    if device == "cuda":
        if isinstance(renderers.get("torch"), str):
            return {**report, "torch": {"unavailable": renderers["torch"]}}
        gpu = _bench_renderer(renderers["torch"], verts, topology, cameras.to("cuda"), repeats, "cuda")
        gpu.update(_bench_field(verts, topology, cameras.to("cuda"), renderers["torch"], repeats, "cuda"))
        return {**report, "gpu": torch.cuda.get_device_name(), "torch": gpu}
    for name, renderer in renderers.items():
        if isinstance(renderer, str):
            report[name] = {"unavailable": renderer}
            continue
        report[name] = _bench_renderer(renderer, verts, topology, cameras, repeats, "cpu")
        if hasattr(renderer, "gl_renderer"):
            report[name]["gl_renderer"] = renderer.gl_renderer
    if isinstance(renderers.get("torch"), str):
        return report
    report.update(_bench_field(verts, topology, cameras, renderers["torch"], repeats, "cpu"))
    ours, theirs = report["torch"], report.get("moderngl", {})
    for key in ours:
        if key in theirs and theirs[key]:
            report.setdefault("torch_over_moderngl", {})[key] = round(ours[key] / theirs[key], 3)
    report["frame_256_within_target"] = ours["frame_fwd_bwd_256_ms"] <= TARGET_FRAME_256_MS
    report["field_within_target"] = report["field_fwd_bwd_ms"] <= TARGET_FIELD_MS
    return report
