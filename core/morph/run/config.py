"""Configuration of ``morph run``: sections ``optim``, ``schedule``, ``run``, ``export``, and
:class:`CoreConfig`, every core section of a run composed. Thesis §5.1 recipe.

Each section lives beside the code it configures (``camera``, ``shading``, ``appearance`` in
:mod:`morph.render.config`, ``sds`` in :mod:`morph.sds.config`); the run, which uses them all,
composes them here, above them, into the schema :func:`morph.run.resolve_config` resolves.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..config.fields import MAX_IMAGE_SIDE, StrEnum, setting
from ..render.config import CameraConfig, FieldConfig, ShadingConfig
from ..sds.config import SDSConfig

__all__ = ["OptimConfig", "ScheduleConfig", "RunConfig", "ExportConfig", "CoreConfig", "RESUMABLE_KEYS",
           "ObjectiveName", "KernelSelection", "ReconstructionLoss", "RestPose", "HiddenBody"]


# Enumerated settings: each member's name is its value, because omegaconf reads and writes an
# Enum field by member name (config.yaml keeps `objective: sds`) and a StrEnum member compares
# equal to, hashes and formats as its text (``run.objective == "sds"`` keeps working).
class ObjectiveName(StrEnum):
    """``run.objective``: what the rendered views are compared with."""

    sds = "sds"
    reconstruction = "reconstruction"


class KernelSelection(StrEnum):
    """``run.kernels``: compiled kernels where they serve, or the torch references everywhere."""

    auto = "auto"
    reference = "reference"


class ReconstructionLoss(StrEnum):
    """``run.reconstruction_loss``: the rgb term of the reconstruction objective."""

    l2 = "l2"
    l1 = "l1"


class RestPose(StrEnum):
    """``export.rest_pose``: the outputs' rest (bind) pose."""

    A = "A"
    T = "T"


class HiddenBody(StrEnum):
    """``export.hidden_body``: whether the exported body holds the polygons its layers hide."""

    delete = "delete"
    keep = "keep"


@dataclass
class OptimConfig:
    iterations: int = setting(7000, low=1, example="-n 500")  # optimisation steps
    lr_coefficients: float = 0.01  # AdamW learning rate of the shape coefficients z
    lr_encoding: float = 0.01  # learning rate of the hash-grid encodings (albedo and background fields)
    lr_mlp: float = 0.001  # learning rate of the fields' MLPs
    betas: list[float] = field(default_factory=lambda: [0.9, 0.99])  # AdamW (beta1, beta2)
    eps: float = 1e-15  # AdamW epsilon
    weight_decay: float = 0.01  # AdamW weight decay (pulls z toward 0, the middle of the box)
    clip_box: bool = True  # False: thesis ablation without the AABB


@dataclass
class ScheduleConfig:
    low_resolution: int = setting(64, low=8, high=MAX_IMAGE_SIDE)  # render side (pixels) of the first low_resolution_steps steps
    high_resolution: int = setting(256, low=8, high=MAX_IMAGE_SIDE)  # render side (pixels) after that
    low_resolution_steps: int = 500  # steps rendered at low_resolution


@dataclass
class RunConfig:
    """Section ``run``. ``device`` and ``deterministic`` are text, not Enums: ``cuda:N`` is an open set,
    and YAML 1.1 reads a bare ``on``/``off`` as a boolean, whose spellings ``wants_determinism`` accepts."""

    prompt: str = ""  # what to make, e.g. 'an old sea captain'
    # what the text encoder gets: a format string with {prompt}; "" = the geometric prior's own
    # (body: "{prompt}, shaved head, wearing a tank top"), "{prompt}" = the prompt as typed
    prompt_template: str = ""
    objective: ObjectiveName = ObjectiveName.sds  # "sds" (diffusion prior) or "reconstruction" (fit given views)
    reference: str = ""  # reconstruction: folder of reference views + cameras.json
    seed: int = 0  # seed of z's initial noise, the cameras and the diffusion noise
    device: str = "auto"  # "auto" | "cpu" | "cuda" | "cuda:N"
    deterministic: str = "auto"  # torch's deterministic kernels: "auto" (CPU only), "on", "off"
    kernels: KernelSelection = KernelSelection.auto  # "auto": compiled kernels where they serve (numba on the CPU, Triton on CUDA); "reference": the torch formulations everywhere
    # CPU threads of torch and the field kernels: 0 = auto (OMP_NUM_THREADS if set, else the CPUs this process may use)
    threads: int = 0
    output: str = ""  # default: runs/<prompt slug>
    # write checkpoint.pt every N steps (0: never), for --resume
    checkpoint_every: int = setting(500, low=0, example="run.checkpoint_every=500 (0: only at the end)")
    keep_checkpoint: bool = False  # keep checkpoint.pt after the outputs are written (to extend the run later)
    # write a preview/ contact sheet every N steps (0: never)
    preview_every: int = setting(250, low=0, example="run.preview_every=250 (0: no previews)")
    preview_resolution: int = setting(128, low=8, high=MAX_IMAGE_SIDE)  # side of each view in preview/ contact sheets
    view_every: int = 50  # `morph run --view`: refresh shape and albedo every N steps (0: first and last only)
    view_texture_resolution: int = 128  # texels per UDIM tile of the live view's albedo bake
    texture_resolution: int = setting(1024, low=8, high=8192)  # texels per side of each baked UDIM texture
    # texels of gutter (edge padding) around every UV island of the baked textures;
    # 32 = 2^(4+1): mip level 4 reads no background along seams (docs: Making an asset)
    texture_padding: int = setting(32, low=0, high=8192, example="run.texture_padding=32 (0: no gutter)")
    turntable_resolution: int = setting(256, low=8, high=MAX_IMAGE_SIDE)  # side of each view in turntable.png
    # write the first N shape components as extra morph targets / blend shapes pc1..pcN in
    # mesh.glb and mesh.usdc (weight 1 adds the box's upper bound to pc_k); 0: none
    export_shape_keys: int = 0
    # reconstruction objective: "l2" or "l1" on rgb; the mask (alpha) term is weighted by mask_weight
    reconstruction_loss: ReconstructionLoss = ReconstructionLoss.l2
    mask_weight: float = 1.0  # reconstruction objective: weight of the mask (alpha) term
    # give up (RunError) after this many consecutive steps with a non-finite gradient
    max_consecutive_skipped: int = 100


@dataclass
class ExportConfig:
    """Section ``export``: how the outputs (mesh.obj, mesh.glb, mesh.usdc, morph vrm, morph animate) are bound."""

    # "A": the rig's own rest (MakeHuman's A pose, upper arms 47° below level); "T": re-bound to a T pose,
    # arms level and legs straight, as Unity's Humanoid, Mixamo and VRM 1.0 expect (docs: Animation, Rest pose)
    rest_pose: RestPose = RestPose.A
    # levels of detail: proxy meshes of the prior's asset catalogue (kind proxymeshes, e.g. proxy741), each
    # written as lods/<name>.glb|.usdc|.obj on the same skeleton (docs: Assets, Levels of detail)
    lods: list[str] = field(default_factory=list)
    # the body polygons a worn layer hides (geometry.delete_hidden decides what is drawn and optimised):
    # "delete" them from the exported body, as engines expect and MPFB2's Mask modifier does; "keep" them
    # (clothes that come off in the engine; the kept skin pokes through in motion) (docs: Assets, Hidden body parts)
    hidden_body: HiddenBody = HiddenBody.delete


@dataclass
class CoreConfig:
    """The core sections of a run's config, the lowest layer of every resolved config (plugin sections join it there)."""

    run: RunConfig = field(default_factory=RunConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    sds: SDSConfig = field(default_factory=SDSConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    shading: ShadingConfig = field(default_factory=ShadingConfig)
    appearance: FieldConfig = field(default_factory=FieldConfig)
    export: ExportConfig = field(default_factory=ExportConfig)


#: keys that may differ between a run and its ``--resume`` without changing its result
RESUMABLE_KEYS = ("optim.iterations", "run.checkpoint_every", "run.preview_every",
                  "run.preview_resolution", "run.output", "run.max_consecutive_skipped",
                  "run.texture_resolution", "run.texture_padding", "run.turntable_resolution", "run.keep_checkpoint",
                  "run.view_every", "run.view_texture_resolution", "run.export_shape_keys", "export.rest_pose",
                  "export.lods", "export.hidden_body")
