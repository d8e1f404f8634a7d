"""``morph view RUN``: one run folder in the browser, re-shaped live, saved as a new run folder.

The prior is rebuilt from the run's ``config.yaml`` through the registry (as ``morph edit``
does), so a shape slider calls ``prior.vertices`` and ``prior.joints`` for the new coefficients;
a run with ``export.rest_pose=T`` is shown re-bound to its T pose (:mod:`morph.animation.rest_pose`),
as its files hold it.
Sliders cover the first ``components`` coefficients (named ``pc1``… as in ``morph edit --set``)
over the prior's box; expression sliders (0..1) add ``topology.expression_deltas``. The texture
menu lists the complete runs of the same prior beside this one; picking one shows its textures
(as ``morph swap-texture`` would). "Save as" writes a new run folder through
:func:`morph.run.editing.edit_run` / :func:`~morph.run.editing.swap_texture` — expressions are
not part of a run folder (the GLB carries them as morph targets) and are not saved.

A mesh made of parts (``tile_names``: a dressed body) gets a "Show <part>" toggle per part (in
the "Parts" folder), every part shown at first; a toggle hides that part in every display mode.

A run with levels of detail (``export.lods``, listed in ``run.json``) gets a "Level of detail" menu:
picking a LOD shows it instead of the full mesh — the proxy refitted to the sliders' shape
(:class:`morph.layers.lod.Lod`), with its expressions and rest pose, textured with the LOD's own
baked files (``lods/textures/``; the texture menu changes the full mesh's only).

A folder without ``run.json`` (interrupted, or still being written) opens read-only.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..errors import MorphError, RunFolderError, UsageError
from ..protocols import is_rigged
from ..animation.asset import asset_target, rest_vertices
from ..animation.rest_pose import Rebinding, check_rest_pose, rebinding
from ..run.folder import RUN_MARKER, RunRecord, is_complete, load_run, prior_joints, rebuild_prior, rest_pose_setting
from .scene import DISPLAY_MODES, MeshScene, frame_camera

__all__ = ["RunView", "same_prior_runs", "THIS_RUN", "FULL_MESH"]

THIS_RUN = "(this run)"
#: the "Level of detail" menu's entry for the run's own mesh
FULL_MESH = "full mesh"
_EXPRESSION_SLIDERS_OPEN = 12  # more expressions than this start in a closed folder (ictface has 53)


def _prior_name(folder: Path) -> str | None:
    try:
        return str(json.loads((folder / "coefficients.json").read_text(encoding="utf-8"))["prior"]["name"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def same_prior_runs(folder: Path, prior_name: str) -> dict[str, Path]:
    """Folder name -> path of each other complete run of prior ``prior_name`` beside ``folder``."""
    folder = Path(folder).resolve()
    runs = {}
    for sibling in sorted(folder.parent.iterdir()):
        if sibling.is_dir() and sibling != folder and not sibling.name.startswith(".") \
                and _prior_name(sibling) == prior_name and is_complete(sibling):
            runs[sibling.name] = sibling
    return runs


class RunView:
    """The viewer of one run folder on ``server``: scene, sliders, texture menu, save button."""

    def __init__(self, server: Any, folder: str | Path, components: int = 10, root: str = "/asset"):
        self.server, self.folder, self.root = server, Path(folder), root
        self.read_only = not (self.folder / RUN_MARKER).is_file()
        self.record: RunRecord = load_run(self.folder, require_complete=not self.read_only)
        self.prior = rebuild_prior(self.record)
        self.rest_pose = check_rest_pose(rest_pose_setting(self.record.config), self.prior, self.record.prior_name)
        lower, upper = (b.detach().cpu().float() for b in self.prior.bounds)
        self.lower, self.upper = lower, upper
        self.coefficients = self.record.coefficients.clone()
        topology = self.prior.topology
        self.expression_weights = np.zeros(len(topology.expression_names))
        self.texture_source: Path | None = None  # None: this run's own textures
        self._gui: list[Any] = []
        self.scene = MeshScene(server, topology, root)
        self.lod_names = [str(entry["name"]) for entry in (self.record.manifest or {}).get("lods", []) or []]
        self.lod: str | None = None  # the level of detail shown (None: the full mesh)
        self._lods: dict[str, tuple[Any, MeshScene]] = {}  # built when first picked
        self.scene.set_orm(self.record.orm or None)  # this shape's occlusion, the prior's regions
        self.scene.set_textures(self.record.textures or None)
        self._build_gui(min(int(components), self.record.num_coefficients))
        self._reshape()
        frame_camera(server, self.scene.verts_world)

    # -- what the sliders drive ---------------------------------------------------------------------

    def rebinding(self) -> Rebinding | None:
        """The T re-binding of the current shape (the run's ``export.rest_pose=T``), else None."""
        if self.rest_pose != "T":
            return None
        topology = self.prior.topology
        return rebinding(asset_target(self.prior, self.coefficients), rest_vertices(self.prior, self.coefficients),
                         topology.skin_joints, topology.skin_weights)

    def vertices_world(self, rebound: Rebinding | None = None, asset: Any | None = None) -> torch.Tensor:
        """[N, 3] the current shape with the current expression weights, world frame, in the run's
        rest pose (``rebound``: the current shape's :meth:`rebinding` of ``asset``, computed when not given).
        ``asset``: the prior (default) or one of its levels of detail (:class:`morph.layers.lod.Lod`)."""
        asset = self.prior if asset is None else asset
        device = self.prior.bounds[0].device
        with torch.no_grad():
            verts = asset.vertices(self.coefficients[None].to(device))[0].cpu()
        deltas = asset.topology.expression_deltas
        if deltas is not None and self.expression_weights.any():
            weights = torch.as_tensor(self.expression_weights, dtype=verts.dtype)
            verts = verts + torch.einsum("e,enc->nc", weights, deltas.to(verts.dtype).cpu())
        rebound = rebound if rebound is not None else self._rebinding_of(asset)
        if rebound is not None:  # re-binding is affine per vertex: expressions added at A land where T puts them
            verts = torch.as_tensor(rebound.vertices(verts.double().numpy()), dtype=verts.dtype)
        return verts

    def _rebinding_of(self, asset: Any) -> Rebinding | None:
        """:meth:`rebinding` for ``asset`` (the prior or a LOD: its own vertices and skin on the prior's skeleton)."""
        if asset is self.prior or self.rest_pose != "T":
            return self.rebinding()
        topology = asset.topology
        return rebinding(asset_target(self.prior, self.coefficients), rest_vertices(asset, self.coefficients),
                         topology.skin_joints, topology.skin_weights)

    def _reshape(self) -> None:
        asset, scene = self._lods[self.lod] if self.lod is not None else (self.prior, self.scene)
        rebound = self._rebinding_of(asset)
        if rebound is not None:
            joints = torch.as_tensor(rebound.heads_to)
        else:
            joints = prior_joints(self.prior, self.coefficients.to(self.prior.bounds[0].device))
        scene.update(self.vertices_world(rebound, asset), None if joints is None else joints.cpu())

    def set_lod(self, label: str) -> None:
        """Show the level of detail ``label`` of the "Level of detail" menu (``FULL_MESH`` for the run's own mesh)."""
        options = (FULL_MESH, *self.lod_names)
        if label not in options:
            raise UsageError(f"{label!r} is not a level of detail of {self.folder}; choose one of {list(options)}")
        if self.lod_menu is not None:
            self.lod_menu.value = label

    def _show_lod(self, label: str) -> None:
        name = None if label == FULL_MESH else label
        if name is not None and name not in self._lods:
            self._lods[name] = self._lod_scene(name)
        self.lod = name
        self.scene.set_visible(name is None)
        for other, (_, scene) in self._lods.items():
            scene.set_visible(other == name)
        self._reshape()

    def _lod_scene(self, name: str) -> tuple[Any, MeshScene]:
        """The :class:`~morph.layers.lod.Lod` ``name`` of the run's prior and its scene, textured with its own files."""
        from ..layers.lod import build_lods
        from ..run.lod_outputs import LODS_FOLDER

        [lod] = build_lods([name], self.prior)
        scene = MeshScene(self.server, lod.topology, f"{self.root}_lods/{name}")  # beside the full mesh's nodes
        scene.set_mode(self.display.value)
        scene.show_skeleton(self.skeleton.value)
        textures = self.folder / LODS_FOLDER / "textures"
        images = {kind: {int(path.name.split(".")[-2]): path.read_bytes()
                         for path in sorted(textures.glob(f"{name}.{kind}.*.png"))} for kind in ("albedo", "orm")}
        scene.set_orm(images["orm"] or None)
        scene.set_textures(images["albedo"] or None)
        return lod, scene

    def _scenes(self) -> list[MeshScene]:
        """The full mesh's scene and every level of detail's built so far."""
        return [self.scene, *(scene for _, scene in self._lods.values())]

    def set_coefficient(self, name: str, value: float) -> float:
        """Move slider ``name`` (``pc1``…) to ``value`` clamped into the prior's box; returns the value set."""
        if name not in self.shape_sliders:
            raise UsageError(f"no slider {name!r}; this view has {', '.join(self.shape_sliders)} "
                             f"(open it with more --components)")
        self.shape_sliders[name].value = float(value)  # its callback clamps and re-shapes
        return float(self.coefficients[int(name[2:]) - 1])

    def set_expression(self, name: str, weight: float) -> None:
        if name not in self.expression_sliders:
            raise UsageError(f"no expression {name!r}; this prior has {', '.join(self.expression_sliders) or 'none'}")
        self.expression_sliders[name].value = float(weight)

    def set_texture_source(self, label: str) -> None:
        """Show the textures of the run ``label`` of the texture menu (``THIS_RUN`` for this run's own)."""
        if label not in self.texture_menu.options:
            raise UsageError(f"{label!r} is not in the texture menu; choose one of {list(self.texture_menu.options)}")
        self.texture_menu.value = label

    # -- GUI ----------------------------------------------------------------------------------------

    def _build_gui(self, components: int) -> None:
        gui = self.server.gui
        folder = gui.add_folder(f"Run {self.folder.name}")
        self._gui.append(folder)
        with folder:
            if self.read_only:
                self.notice = gui.add_markdown(
                    f"**Read-only:** `{self.folder}` has no `{RUN_MARKER}` (interrupted, or still being "
                    f"written); finish it with `morph run --resume -o {self.folder}` to edit it.")
            else:
                self.notice = None
            self.display = gui.add_dropdown("Display", DISPLAY_MODES, initial_value="albedo")
            self.display.on_update(lambda _: [scene.set_mode(self.display.value) for scene in self._scenes()])
            self.skeleton = gui.add_checkbox("Skeleton", False, disabled=not is_rigged(self.prior))
            self.skeleton.on_update(lambda _: [scene.show_skeleton(self.skeleton.value) for scene in self._scenes()])
            self.lod_menu = None
            if self.lod_names:  # export.lods: the run's levels of detail, one at a time instead of the full mesh
                self.lod_menu = gui.add_dropdown("Level of detail", (FULL_MESH, *self.lod_names),
                                                 initial_value=FULL_MESH)
                self.lod_menu.on_update(lambda _: self._show_lod(self.lod_menu.value))
            self.part_toggles = {}
            if self.scene.part_names:  # a mesh made of parts (a dressed body): one toggle each, all shown
                with gui.add_folder("Parts"):
                    for name in self.scene.part_names:
                        self.part_toggles[name] = self._part_toggle(name)
            self.shape_sliders = {}
            with gui.add_folder("Shape"):
                for k in range(components):
                    self.shape_sliders[f"pc{k + 1}"] = self._shape_slider(k)
            self.expression_sliders = {}
            names = self.prior.topology.expression_names
            if names:
                with gui.add_folder("Expressions", expand_by_default=len(names) <= _EXPRESSION_SLIDERS_OPEN):
                    for e, name in enumerate(names):
                        self.expression_sliders[name] = self._expression_slider(e, name)
            self.siblings = same_prior_runs(self.folder, self.record.prior_name)
            self.texture_menu = gui.add_dropdown("Textures", (THIS_RUN, *self.siblings), initial_value=THIS_RUN)
            self.texture_menu.on_update(lambda _: self._swap_texture(self.texture_menu.value))
            default = self.folder.parent / f"{self.folder.name}-view"
            self.save_path = gui.add_text("Save as", str(default), disabled=self.read_only)
            self.save_button = gui.add_button("Save as new run", disabled=self.read_only)
            self.save_button.on_click(lambda event: self._save_clicked(event))
            self.status = gui.add_markdown("")

    def _shape_slider(self, k: int):
        low, high = float(self.lower[k]), float(self.upper[k])
        value = min(max(float(self.coefficients[k]), low), high)
        slider = self.server.gui.add_slider(f"pc{k + 1}", min=low, max=high, step=(high - low) / 1000,
                                            initial_value=value, disabled=self.read_only)

        def moved(_):
            clamped = min(max(float(slider.value), low), high)
            if clamped != slider.value:
                slider.value = clamped  # a typed number outside the box; re-enters with the clamped value
                return
            self.coefficients[k] = clamped
            self._reshape()
        slider.on_update(moved)
        return slider

    def _part_toggle(self, name: str):
        toggle = self.server.gui.add_checkbox(f"Show {name}", True)
        toggle.on_update(lambda _: self.scene.set_part_visible(name, toggle.value))
        return toggle

    def set_part_visible(self, name: str, on: bool) -> None:
        """Tick or clear the "Show <part>" toggle of part ``name``."""
        if name not in self.part_toggles:
            raise UsageError(f"no mesh part {name!r}; this run's mesh has {', '.join(self.part_toggles) or 'no parts'}")
        self.part_toggles[name].value = bool(on)

    def _expression_slider(self, e: int, name: str):
        slider = self.server.gui.add_slider(name, min=0.0, max=1.0, step=0.01, initial_value=0.0)

        def moved(_):
            self.expression_weights[e] = min(max(float(slider.value), 0.0), 1.0)
            self._reshape()
        slider.on_update(moved)
        return slider

    def _swap_texture(self, label: str) -> None:
        if label == THIS_RUN:
            self.texture_source = None
            self.scene.set_textures(self.record.textures or None)
        else:
            self.texture_source = self.siblings[label]
            self.scene.set_textures(load_run(self.texture_source).textures)

    # -- saving -------------------------------------------------------------------------------------

    def changed_coefficients(self) -> dict[str, float]:
        """``{"pc3": value}`` for each coefficient moved away from the run's (the ``--set`` form)."""
        return {f"pc{k + 1}": float(self.coefficients[k]) for k in range(self.record.num_coefficients)
                if not math.isclose(float(self.coefficients[k]), float(self.record.coefficients[k]), abs_tol=1e-7)}

    def save(self, output: str | Path, overwrite: bool = False) -> Path:
        """Write the current shape and texture choice as a new run folder (``morph edit``'s code path)."""
        from ..run.editing import edit_run, swap_texture

        if self.read_only:
            raise RunFolderError(f"{self.folder} is incomplete (no {RUN_MARKER}); it opens read-only and cannot be saved "
                             f"from — finish it first with `morph run --resume -o {self.folder}`")
        output, changes = Path(output), self.changed_coefficients()
        if self.texture_source is None and not changes:
            raise UsageError("nothing to save: move a shape slider or pick other textures first")
        if changes:
            edit_run(self.record, changes, output, overwrite=overwrite)
        if self.texture_source is not None:
            # the swap reads the edited shape back from ``output`` and replaces it atomically
            swap_texture(output if changes else self.record, self.texture_source, output, overwrite=bool(changes))
        return output

    def _save_clicked(self, event: Any) -> None:
        try:
            path = self.save(self.save_path.value)
        except MorphError as exc:
            self.status.content = f"**Not saved:** {exc}"
            return
        self.status.content = f"Saved `{path}`"
        if event is not None and event.client is not None:
            event.client.add_notification("Saved", str(path), auto_close_seconds=5.0)

    def close(self) -> None:
        for handle in self._gui:
            handle.remove()
        for scene in self._scenes():
            scene.remove()
