"""The compiled kernels of the render path, in one room, and the registry that chooses them.

Each module is named after the op it replaces and holds only compiled code (numba loops on the
CPU, Triton on CUDA) and its autograd wrapper; the torch reference stays at the op's call site,
which registers the op (:mod:`.registry`). Modules:

* :mod:`.hashgrid_encode` (numba) and :mod:`.hashgrid_encode_triton`: the hash-grid lookup;
* :mod:`.sigmoid_mlp`: the fields' MLP backward;
* :mod:`.raster_fragments`: covered pixels, barycentrics and interpolation of the fragments;
* :mod:`.vertex_normals` and :mod:`.lambertian_shading`;
* :mod:`.silhouette_pairs`: the silhouette-edge search of the antialiasing;
* :mod:`.upsample_background`: the background's bilinear upsampling;
* :mod:`.composite`: compositing and the silhouette blend.

The ``torch`` renderer plugin keeps its rasterizer kernel in the plugin and registers it here.

Names are imported lazily: importing the package imports neither torch nor numba.
"""

from __future__ import annotations

from ..lazy import attach

_EXPORTS = {
    **{name: "morph.kernels.registry" for name in (
        "Kernel", "KernelCase", "register", "registered", "kernel", "implementation", "dispatch", "resolve",
        "available", "torch_formulations", "kernel_selection", "check_selection", "reference_only", "same_float", "as_numpy",
        "SELECTIONS", "CHOICES")},
    **{name: "morph.kernels.compile_cache" for name in ("kernel_modules", "uncached_kernels")},
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)
