"""``morph animate RUN MOTION -o OUT``: a motion clip on a finished run's asset, as a new folder.

The run folder is read as ``morph edit`` reads it (complete, hashes as recorded), its prior is
rebuilt from ``config.yaml`` and its shape from ``coefficients.json``; the motion file is read
once (:func:`morph.io.motion.read_motion_file`: format, SHA-256 and content from one read) and put
onto that asset (:func:`~.readers.read_motion`), optionally resampled (``fps``) and cut
(``frames``), and the animation folder is built under a temporary name and moved into place::

    mesh.glb            skinned mesh + glTF animation (joint rotations, root travel, morph-target weights)
    mesh.usdc           USD with the UsdSkelAnimation bound to the skeleton (time code = frame)
    textures/           the run's albedo and ORM PNGs, byte for byte (mesh.usdc references them)
    coefficients.json   the run's shape, and config.yaml its settings (so the folder rebuilds its asset)
    clip.npz            the clip on this asset, in morph's conventions (morph.animation.clip), relative
                        to the asset's rest (the run's export.rest_pose: A, or T re-bound)
    frames.png          contact sheet: evenly spaced frames, front and side views
    preview.gif         animated preview (Pillow's GIF encoder), front and side
    animation.json      written last: provenance (run, motion file + SHA-256, format, fps, frames,
                        rig, driven and unmapped joints, driven expressions) and the file list

The folder is an owned folder of kind ``animation`` (``--overwrite`` replaces only such a folder).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ..atomic import atomic_path, write_bytes, write_json
from ..digest import file_sha256
from ..errors import ConfigError, InputFileError
from ..input_paths import path_problem
from ..io.motion import SKELETAL_FORMATS, MotionFile, read_motion_file
from ..owned_folder import FolderKind, check_output_path, replace_folder
from ..prior import ProgressCallback, no_progress
from .budget import LARGE_WRITE, MAX_FRAMES, check_fps, check_frame_count, frames_at, megabytes, written_bytes
from .bvh import bvh_frames
from .clip import AnimationTarget, Clip
from ..export.glb_animation import driven_joints

__all__ = ["animate_run", "AnimateResult", "ANIMATION_FOLDER", "ANIMATION_MARKER", "ANIMATION_FORMAT",
           "check_clip", "save_clip", "load_clip", "is_animation_folder"]

ANIMATION_MARKER = "animation.json"
ANIMATION_FORMAT = "morph-animation"
_CHUNK = 16  # frames posed at once for the previews (the body: ~16 × 13,718 × 9 influences)

ANIMATION_FOLDER = FolderKind(
    "animation", ("mesh.glb", "mesh.usdc", "textures/albedo.*.png", "textures/orm.*.png", "coefficients.json", "config.yaml", "clip.npz",
                  "frames.png", "preview.gif", ANIMATION_MARKER),
    what="animation folder")


@dataclass
class AnimateResult:
    """What ``animate_run`` wrote: the folder, the clip as written, and the facts of ``animation.json``."""

    folder: Path
    clip: Clip
    document: dict = field(default_factory=dict)


def check_clip(clip: Clip, target: AnimationTarget, motion: Path) -> None:
    """``InputFileError`` unless ``clip`` animates something ``target``'s asset has."""
    if len(clip.joint_names) and not len(target.joint_names):
        raise InputFileError(f"{motion} moves a skeleton but the asset has none (an unrigged prior); animate a rigged "
                             f"run (e.g. --geom body) or give a face capture (.csv) for its expressions")
    if len(clip.joint_names) and tuple(clip.joint_names) != tuple(target.joint_names):
        raise InputFileError(f"{motion}: the reader returned joints that are not the asset's; this is a reader bug, "
                             f"please report it with the file")
    unknown = [n for n in clip.expression_names if n not in target.expression_names]
    if unknown:
        raise InputFileError(f"{motion} drives expressions {unknown[:5]} that the asset does not have; its expressions "
                             f"are {list(target.expression_names)[:6]}{'…' if len(target.expression_names) > 6 else ''}")
    if clip.num_frames < 1 or not (len(clip.joint_names) or len(clip.expression_names)):
        raise InputFileError(f"{motion} holds nothing this asset has (no joint it moves, no expression it drives); "
                             f"give a clip for this rig or its expressions")
    if len(clip.joint_names) and len(clip.expression_names) and \
            np.asarray(clip.expression_weights).shape[0] != clip.num_frames:
        raise InputFileError(f"{motion}: the reader gave {clip.num_frames} skeletal frames but "
                             f"{np.asarray(clip.expression_weights).shape[0]} frames of expression weights; "
                             f"this is a reader bug, please report it with the file")
    if not np.isfinite(np.asarray(clip.rotations, dtype=np.float64)).all() or \
            not np.isfinite(np.asarray(clip.expression_weights, dtype=np.float64)).all() or \
            not np.isfinite(np.asarray(clip.root_translation, dtype=np.float64)).all():
        raise InputFileError(f"{motion} gives non-finite values (NaN or inf); the file is damaged")


def save_clip(path: Path, clip: Clip) -> Path:
    """``clip.npz``: the clip's arrays and names, atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as handle:
            np.savez(handle, fps=np.float64(clip.fps), joint_names=np.array(clip.joint_names, dtype=str),
                     rotations=np.asarray(clip.rotations, dtype=np.float64),
                     root_translation=np.asarray(clip.root_translation, dtype=np.float64),
                     expression_names=np.array(clip.expression_names, dtype=str),
                     expression_weights=np.asarray(clip.expression_weights, dtype=np.float64),
                     source=np.array(clip.source))
    return path


def load_clip(path: Path) -> Clip:
    """The clip ``save_clip`` wrote."""
    with np.load(path, allow_pickle=False) as data:
        return Clip(fps=float(data["fps"]), joint_names=tuple(str(n) for n in data["joint_names"]),
                    rotations=data["rotations"], root_translation=data["root_translation"],
                    expression_names=tuple(str(n) for n in data["expression_names"]),
                    expression_weights=data["expression_weights"], source=str(data["source"]))


def is_animation_folder(folder: Path) -> bool:
    """True for a folder ``morph animate`` finished (its ``animation.json`` says so)."""
    import json

    try:
        document = json.loads((Path(folder) / ANIMATION_MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(document, dict) and document.get("format") == ANIMATION_FORMAT


def _read_clip(motion: MotionFile, target: AnimationTarget, fps: float | None = None) -> Clip:
    from .readers import read_motion

    if not len(target.joint_names) and motion.moves_skeleton:
        raise InputFileError(f"{motion.path} moves a skeleton but the asset has none (an unrigged prior); animate a "
                             f"rigged run (e.g. --geom body) or give a face capture (.csv) for its expressions")
    # skeletal readers sample the source at the rate asked for (finer than resampling their output)
    options = {"fps": float(fps)} if fps is not None and motion.format in (*SKELETAL_FORMATS, "gltf") else {}
    clip = read_motion(motion, target, **options)
    check_clip(clip, target, motion.path)
    return clip


def _retimed(clip: Clip, fps: float | None, frames: str | None) -> tuple[Clip, list[int]]:
    from .timing import parse_frame_range, resample, select_frames

    if fps is not None:
        clip = resample(clip, float(fps))
    start, stop = 0, clip.num_frames
    if frames:
        start, stop = parse_frame_range(frames, clip.num_frames)
        clip = select_frames(clip, start, stop)
    return clip, [start, stop]


def _check_budget(motion: Path, source_frames: int, source_fps: float, fps: float | None, frames: str | None,
                  max_frames: int) -> None:
    """``ConfigError`` when the clip, resampled to ``fps`` and cut to ``frames``, has more than ``max_frames``."""
    from .timing import parse_frame_range

    count = frames_at(source_frames, source_fps, fps)
    if frames:
        start, stop = parse_frame_range(frames, count)
        count = stop - start
    check_frame_count(count, float(fps) if fps is not None else source_fps, max_frames, str(motion))


def animate_run(run: str | Path, motion: str | Path, output: str | Path, overwrite: bool = False,
                fps: float | None = None, frames: str | None = None, sheet_columns: int = 8, size: int = 256,
                renderer: str | None = None, progress: ProgressCallback = no_progress,
                max_frames: int = MAX_FRAMES) -> AnimateResult:
    """Put ``motion`` on run ``run``'s asset and write the animation folder ``output`` (module docstring).

    Args:
        fps: resample the clip to this frame rate (default: the file's).
        frames: ``"A:B"``, frames A (included) to B (excluded) after resampling (default: all).
        sheet_columns: frames on the contact sheet; size: pixels of one view in the previews.
        renderer: renderer plugin of the previews (default: the run's, else ``torch``).
        max_frames: the most frames the clip may have after ``fps`` and ``frames`` (``morph.animation.budget``);
            checked before the frames are posed or written (a BVH file: before it is parsed).
    """
    from .. import __version__
    from ..export import encode_png, texture_filename, write_glb, write_usd
    from ..export.shape_keys import component_shape_keys
    from ..render.pipeline import TextureAlbedo
    from ..run.editing import run_renderer
    from ..run.editing import check_turntable_size
    from ..run.folder import load_run, rebuild_prior, rest_pose_setting, shape_key_count
    from ..run.wear import export_view
    from .asset import asset_at_rest, posed_vertices
    from .preview import contact_sheet, gif_bytes, motion_box, preview_frames, render_frames, sheet_frames

    check_turntable_size(size, "--size")
    if int(sheet_columns) < 1:
        raise ConfigError(f"--sheet-frames {sheet_columns} must be at least 1 (frames on the contact sheet)")
    check_fps(fps)
    if int(max_frames) < 1:
        raise ConfigError(f"--max-frames {max_frames} must be at least 1 (the most frames an animation may have)")
    check_output_path(output, "animation folder")
    record = load_run(run)
    motion = Path(motion)
    problem = path_problem(motion)
    if problem:
        raise InputFileError(f"motion file {motion} {problem}; give a .bvh, .glb/.gltf, Live Link Face .csv or "
                             f"MPFB2 .json file")
    # claimed (and an existing folder refused) before anything is read or drawn; built under a temporary name
    with replace_folder(output, ANIMATION_FOLDER, overwrite=overwrite, command="morph animate") as tmp:
        motion_file = read_motion_file(motion)  # the one read of the motion file: format, SHA-256, content
        if motion_file.format == "bvh":  # its header says how long it is: refuse a huge clip before parsing it
            header = bvh_frames(motion_file)
            if header is not None:
                _check_budget(motion, header[0], header[1], fps, frames, max_frames)
        prior = export_view(rebuild_prior(record), record.config)  # export.hidden_body as the run's files
        # the run's export.rest_pose: the motion is read onto the rig's own rest (every reader's and
        # the retargeter's frame), then re-expressed relative to the asset's rest (a T rest: re-bound)
        asset = asset_at_rest(prior, record.coefficients, rest_pose_setting(record.config), record.prior_name)
        clip = _read_clip(motion_file, asset.rig_target, fps)
        _check_budget(motion, clip.num_frames, clip.fps, fps, frames, max_frames)  # before posing and writing
        clip, frame_range = _retimed(clip, fps, frames)
        read_clip, clip = clip, asset.clip(clip)  # driven joints are those the motion moves, on the rig's rest
        target, topology, rest = asset.target, asset.topology, asset.vertices
        joints_world = asset.joints
        shape_keys = asset.shape_keys(component_shape_keys(prior, shape_key_count(record.config)))
        texture_files = sorted(path for kind in ("albedo", "orm")
                               for path in (record.folder / "textures").glob(f"{kind}.*.png"))
        pngs = {tile: encode_png(image) for tile, image in record.textures.items()}
        albedo = TextureAlbedo.from_topology(topology, record.textures) if record.textures else None
        render_with = run_renderer(record, renderer)

        shown = sheet_frames(clip.num_frames, sheet_columns)
        played, preview_fps = preview_frames(clip.num_frames, clip.fps)
        wanted = sorted(set(shown) | set(played))
        chunks = [wanted[i:i + _CHUNK] for i in range(0, len(wanted), _CHUNK)]  # bounded memory on long clips
        box = None
        for chunk in chunks:
            box = motion_box(posed_vertices(rest, topology, clip, target, chunk), box)
        image_of = {}
        for chunk in chunks:
            images = render_frames(posed_vertices(rest, topology, clip, target, chunk), topology, render_with, albedo,
                                   size, box, progress, done=len(image_of), total=len(wanted))
            image_of.update(zip(chunk, images))

        # driven: moved away from the rest somewhere in the clip (a channel held at rest drives nothing)
        weights = np.asarray(clip.expression_weights, dtype=np.float64)
        expressions = [n for e, n in enumerate(clip.expression_names) if np.abs(weights[:, e]).max() > 0]
        driven = [target.joint_names[j] for j in np.nonzero(driven_joints(read_clip.rotations))[0]] if len(
            clip.joint_names) else []
        document = {
            "format": ANIMATION_FORMAT, "format_version": 1,
            "created": datetime.now(timezone.utc).isoformat(timespec="seconds"), "morph_version": __version__,
            "run": {"folder": str(record.folder.resolve()), "prior": record.prior_name, "prior_version": record.prior_version,
                    "run_json_sha256": file_sha256(record.folder / "run.json")},
            "motion": {"file": str(motion.resolve()), "sha256": motion_file.sha256,
                       "format": motion_file.format, "source": clip.source},
            "fps": clip.fps, "frames": clip.num_frames, "frame_range": frame_range, "duration_s": clip.duration,
            "rig": target.rig, "rest_pose": target.rest_pose,
            "joints": {"driven": driven, "unmapped": [n for n in target.joint_names if n not in driven] if len(
                clip.joint_names) else list(target.joint_names), "root_travel_m": _travel(clip)},
            "expressions": {"driven": expressions,
                            "undriven": [n for n in target.expression_names if n not in expressions]},
            "previews": {"frames.png": {"frames": shown, "views": ["front", "side"]},
                         "preview.gif": {"encoder": "Pillow GIF", "fps": preview_fps, "frames": len(played)}},
        }
        estimate = written_bytes(clip.num_frames, len(clip.joint_names), len(clip.expression_names))
        if estimate > LARGE_WRITE:  # say so before the disk fills, not after
            warnings.warn(f"{clip.num_frames:,} frames: the animation files will take about {megabytes(estimate)} "
                          f"(--frames A:B or a lower --fps makes them smaller)", stacklevel=2)
        for path in texture_files:
            write_bytes(tmp / "textures" / path.name, path.read_bytes())
        orm = {tile: encode_png(image) for tile, image in record.orm.items()} if pngs else {}  # the run's, as its albedo
        write_glb(tmp / "mesh.glb", rest, topology, pngs or None, joints_world, name=record.prior_name,
                  shape_keys=shape_keys, animation=clip, orm=orm or None)
        usd_textures = {tile: f"./textures/{texture_filename(tile)}" for tile in pngs} or None
        usd_orm = {tile: f"./textures/{texture_filename(tile, 'orm')}" for tile in orm} or None
        write_usd(tmp / "mesh.usdc", rest, topology, usd_textures, joints_world, shape_keys=shape_keys,
                  name=record.prior_name, animation=clip, orm_for_tile=usd_orm)
        for name in ("coefficients.json", "config.yaml"):
            if (record.folder / name).is_file():
                write_bytes(tmp / name, (record.folder / name).read_bytes())
        save_clip(tmp / "clip.npz", clip)
        write_bytes(tmp / "frames.png", encode_png(np.asarray(contact_sheet(
            np.stack([image_of[f] for f in shown]), shown, clip.fps))))
        write_bytes(tmp / "preview.gif", gif_bytes(np.stack([image_of[f] for f in played]), preview_fps))
        document["files"] = {p.relative_to(tmp).as_posix(): {"bytes": p.stat().st_size, "sha256": file_sha256(p)}
                             for p in sorted(tmp.rglob("*")) if p.is_file() and not p.name.startswith(".")}
        write_json(tmp / ANIMATION_MARKER, document)
    return AnimateResult(Path(output), clip, document)


def _travel(clip: Clip) -> list[float]:
    """[3] metres the roots move from the first to the last frame (world)."""
    if not len(clip.joint_names):
        return [0.0, 0.0, 0.0]
    translation = np.asarray(clip.root_translation, dtype=np.float64)
    return [round(float(v), 6) for v in translation[-1] - translation[0]]
