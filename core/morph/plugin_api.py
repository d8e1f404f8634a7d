"""What a plugin may import from morph: the declared plugin API.

A plugin (an in-tree one under ``plugins/``, the example prior, or a third party's) reaches the
rest of morph only through the names listed in :data:`PLUGIN_API`; everything else in
``core/morph`` may change without notice. ``tests/test_import_boundaries.py`` reads every
in-tree plugin's imports (``ast``) and fails, naming the file, line and import, on any module or
name not declared here; extending the API means adding the name here and saying so in
``docs/plugins.md`` ("How a plugin plugs in").

Why a module of its own rather than ``morph.__all__``: ``morph``'s top level is the user's API
(lazily re-exported, imports no torch), while a plugin also needs helpers a user never calls
(atomic writes, owned folders, the kernel registry, bench helpers for its suites). Declaring them
by their home module keeps ``import morph`` as small as it is and lets a plugin keep importing
from where a name lives; every name ``morph`` itself exports is part of the plugin API too.

Each entry is ``module -> names`` a plugin may import from it (``from MODULE import NAME``, or
``import MODULE`` / ``from morph import SUBMODULE`` followed by ``SUBMODULE.NAME``).
"""

from __future__ import annotations

from . import __all__ as _MORPH_EXPORTS

__all__ = ["PLUGIN_API", "declared", "DECLARATION"]

#: where the declaration lives, for messages that ask to extend it
DECLARATION = "morph.plugin_api.PLUGIN_API (core/morph/plugin_api.py)"

PLUGIN_API: dict[str, tuple[str, ...]] = {
    # everything morph re-exports (errors, types, protocols, registry, hooks, config, OBJ, priors),
    # and the submodules below by name (``from morph import kernels``)
    "morph": tuple(_MORPH_EXPORTS),
    # the error hierarchy: raise the specific subclass, message one line naming the fix
    "morph.errors": ("MorphError", "ConfigError", "PluginError", "PluginNotFoundError", "DuplicatePluginError",
                     "PluginImportError", "PriorFileError", "TopologyMismatchError", "InvalidMeshError",
                     "WeightsNotFoundError", "CheckpointError", "RendererUnavailableError", "OutputExistsError",
                     "RunError", "InputFileError", "OutputPathError", "DiskFullError", "EvaluationError",
                     "RunFolderError", "ExportError", "UsageError", "MissingDependencyError", "ExternalToolError",
                     "ServiceError", "BindingFileError"),
    # data passed between plugins
    "morph.types": ("MeshTopology", "MaterialRegions", "Cameras", "RasterOutput", "PromptEmbedding", "NoisePrediction"),
    "morph.protocols": ("API_VERSION", "GeometricPrior", "RiggedPrior", "HumanoidPrior", "MaterialPrior", "Renderer",
                        "DiffusionPrior", "Metric", "is_rigged", "is_humanoid", "material_regions_of"),
    # finding and registering plugins; broadcast hooks
    "morph.registry": ("get_plugin_class", "register_plugin", "unregister_plugin", "list_plugins", "PluginInfo"),
    "morph.hooks": ("hookimpl", "get_plugin_manager"),
    # linear priors: the file format, the builder, the OBJ reader, build progress
    "morph.prior": ("LinearModel", "LinearPrior", "load_prior", "save_prior", "prior_digest", "build_linear_model",
                    "ShapeSet", "topology_from_polygons", "ObjMesh", "read_obj", "read_obj_vertices",
                    "ProgressCallback", "no_progress", "rich_progress"),
    # the kernel registry: a plugin registers its compiled kernel (with its equivalence case) and
    # calls it through the one dispatch
    "morph.kernels": ("register", "Kernel", "KernelCase", "dispatch", "resolve", "available"),
    # the humanoid bone map (a rigged prior names its bones)
    "morph.rigs.humanoid": ("humanoid_for", "humanoid_map_problems", "arm_angle_deg", "rest_pose_of"),
    # the ARKit blend-shape names and their ICT FaceKit counterparts (a face prior names its expressions)
    "morph.rigs.arkit": ("ARKIT_BLENDSHAPES", "ICT_FACEKIT", "ICT_ONLY", "arkit_coverage"),
    # writing outputs: atomically, into folders morph owns (marker, --overwrite rules)
    "morph.atomic": ("write_json", "write_text", "atomic_path"),
    "morph.owned_folder": ("FolderKind", "claim_folder", "claim_file", "check_replaceable", "replace_folder",
                           "record_owned_file"),
    "morph.digest": ("file_sha256",),
    "morph.paths": ("cache_dir",),
    "morph.devices": ("resolve_device",),
    "morph.threads": ("run_parallel",),
    # a lazy package ``__init__`` (``import`` of the plugin stays light)
    "morph.lazy": ("attach",),
    # the SDS settings a diffusion plugin reads; a line of ``morph doctor``
    # a plugin's Config declares a field's range with ``setting(default, low=…, high=…)``; a
    # plugin's bench builds other plugins from their defaults with ``default_plugin``
    "morph.config": ("setting", "StrEnum", "default_plugin"),
    "morph.sds": ("SDSConfig",),
    "morph.doctor": ("Check",),
    # a plugin's default downloads, for `morph weights list|fetch` (hook morph_weight_sources)
    "morph.weight_sources": ("DefaultSource", "SourceStatus", "Fetched", "human_size"),
    # layers bound to a template (garments, hair, proxies): binding files, the fitter, catalogues
    # (hook morph_asset_catalogues) and their pinned, checked downloads
    "morph.layers": ("Binding", "AxisReference", "read_binding", "BindingFrame", "Y_UP_DECIMETRES", "LayerFit",
                     "read_layer_mesh", "layer_world_vertices", "Asset", "AssetCatalogue", "PinnedFile",
                     "fetch_pinned_files", "verify_pinned_files", "offline"),
    # wearing them (a plugin's own checks and pictures of its dressed prior): the wrapper and the slots
    "morph.layers.dressing": ("dress",),
    "morph.layers.wear": ("asset_slot",),
    # posing a prior's asset with morph's own skinning along a walk cycle, and drawing the frames
    "morph.animation.asset": ("asset_target", "posed_vertices", "rest_vertices"),
    "morph.animation.mpfb": ("read_walk_cycle",),
    "morph.animation.preview": ("render_frames",),
    # a test mesh (kernel equivalence cases)
    "morph.render.meshes": ("icosphere",),
    # what a plugin's ``morph bench`` suite (hook ``morph_bench_suites``) builds on
    "morph.bench": ("BenchSuite", "option"),
    "morph.bench.run": ("bench_plugins", "build_bench_session", "geometry_session_overrides", "measure_session"),
    "morph.bench.sds": ("sds_step", "VIEWS", "RENDER_SIZE"),
    "morph.bench.timing": ("measure_ms",),
}


def declared(module: str, name: str | None = None) -> bool:
    """Whether a plugin may import ``module`` (``name`` None) or ``name`` from it; for ``morph``
    itself, a declared submodule counts as a name (``from morph import kernels``)."""
    if module not in PLUGIN_API:
        return False
    return name is None or name in PLUGIN_API[module] or (module == "morph" and f"morph.{name}" in PLUGIN_API)
