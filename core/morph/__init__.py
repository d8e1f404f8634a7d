"""morph: text prompt -> production-ready 3D mesh, by score distillation on a 3D morphable model.

The public API is re-exported here. Names are imported lazily so that ``import morph`` (and
``morph --help``) stays fast and does not import torch.
"""

from __future__ import annotations

from .lazy import attach

__version__ = "0.1.0"

_EXPORTS = {
    # errors
    **{name: "morph.errors" for name in (
        "MorphError", "ConfigError", "PluginError", "PluginNotFoundError", "DuplicatePluginError",
        "PluginImportError", "PriorFileError", "TopologyMismatchError", "InvalidMeshError",
        "WeightsNotFoundError", "CheckpointError", "RendererUnavailableError", "OutputExistsError",
        "RunError")},
    # data passed between plugins
    **{name: "morph.types" for name in (
        "MeshTopology", "MaterialRegions", "Cameras", "RasterOutput", "PromptEmbedding", "NoisePrediction")},
    # protocols
    **{name: "morph.protocols" for name in (
        "API_VERSION", "GeometricPrior", "RiggedPrior", "HumanoidPrior", "MaterialPrior", "Renderer", "DiffusionPrior",
        "Metric", "is_rigged", "is_humanoid", "material_regions_of")},
    # registry and hooks
    **{name: "morph.registry" for name in ("list_plugins", "get_plugin_class", "register_plugin",
                                            "unregister_plugin", "PluginInfo")},
    **{name: "morph.hooks" for name in ("hookimpl", "hookspec", "get_plugin_manager")},
    # configuration
    **{name: "morph.run.resolve" for name in ("resolve_config", "section_config")},
    **{name: "morph.config" for name in ("create_plugin", "plugin_config")},
    # the one OBJ reader
    **{name: "morph.io.obj" for name in ("read_obj", "read_obj_vertices", "ObjMesh")},
    # linear priors
    **{name: "morph.prior" for name in ("LinearPrior", "LinearModel", "load_prior", "save_prior",
                                         "box_activation", "box_inverse", "z_init")},
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS, eager=("__version__",))
