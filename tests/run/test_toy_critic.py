"""A toy critic paints one layer (issue #30, "Checked by"): the tiny house wearing the tiny apron and cap.

The critic is an :class:`~morph.run.objective.Objective` plugged into the engine's own session and step
(:func:`morph.run.session.build_session` with ``geometry.wear=apron,cap``, then
:func:`morph.run.step.optimisation_step`): it takes the views of the run's own SDS objective and, as its loss,
rewards red on the cap's pixels only — a per-pixel part mask from the rasterizer's triangle ids
(triangle -> polygon -> UDIM tile -> part, the tile a dressed prior gives each layer). Nothing else is scored.
After 40 AdamW steps the baked cap tile is red and the house's and the apron's tiles keep their colour: each
part has its own albedo field (``appearance.per_part``, :mod:`morph.render.part_field`). With one field for the
whole figure the same 40 steps turn the house as red as the cap (the field is one function of position, its
MLP and coarse levels move everywhere). And a loss on a layer's pixels reaches the body's coefficients through
the layer's vertices only.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from morph.render.bake import bake_textures_with_masks
from morph.render.cameras import normalization
from morph.render.pipeline import render_views
from morph.run.objective import StepLoss
from morph.run.session import build_session
from morph.run.step import optimisation_step
from morph.testing.tiny_layers import registered_tiny_layers

RED = torch.tensor([1.0, 0.0, 0.0])
STEPS = 40


def part_masks(rendered, topology) -> dict[str, torch.Tensor]:
    """part name -> [V, H, W] bool pixels whose visible triangle belongs to that part's UDIM tile."""
    triangle = rendered.raster.triangle_id.long()
    covered = triangle >= 0
    uvs = topology.uvs.to(triangle.device)
    first_uv = topology.polygon_uvs.to(triangle.device)[  # a polygon's tile: its first corner's UV
        torch.cumsum(topology.polygon_sizes.to(triangle.device), 0) - topology.polygon_sizes.to(triangle.device)]
    polygon_tile = (1001 + torch.floor(uvs[first_uv, 0]) + 10 * torch.floor(uvs[first_uv, 1])).long()
    tile = torch.where(covered, polygon_tile[topology.triangle_polygon.to(triangle.device)[triangle.clamp(min=0)]], 0)
    return {name: covered & (tile == number) for number, name in topology.tile_names.items()}


class RedOnOneLayer:
    """The run's own views; loss = squared distance to pure red over ``layer``'s pixels (those whose 5 × 5
    neighbourhood is the layer too: :func:`interior`), and nothing else."""

    def __init__(self, views_from, topology, layer: str) -> None:
        self.views_from, self.topology, self.layer = views_from, topology, layer
        self.uses_background_field = views_from.uses_background_field
        self.pixels_seen = 0

    def views(self, step, generators, verts_world):
        return self.views_from.views(step, generators, verts_world)

    def loss(self, rendered, views, step, generators) -> StepLoss:
        # the part's own pixels: a silhouette pixel at the cap's rim blends in the house behind it (antialiasing)
        mask = interior(part_masks(rendered, self.topology)[self.layer])
        self.pixels_seen += int(mask.sum())
        return StepLoss(loss=red_loss(rendered.rgb, mask), t=[])


def interior(mask: torch.Tensor) -> torch.Tensor:
    """[V, H, W] bool: the pixels of ``mask`` whose 24 neighbours (5 × 5) are in it too (no silhouette blends in a colour
    of what lies beside the part)."""
    return -torch.nn.functional.max_pool2d(-mask[:, None].float(), 5, stride=1, padding=2)[:, 0] > 0.5


def red_loss(rgb: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean over the masked pixels of |rgb - red|²; [V, 3, H, W] rgb, [V, H, W] bool mask."""
    pixels = rgb.permute(0, 2, 3, 1)[mask]
    return ((pixels - RED.to(rgb.device)) ** 2).sum(dim=1).sum() / mask.sum().clamp(min=1)


def _bake(session, verts):
    textures, islands = bake_textures_with_masks(session.prior.topology, verts, session.state.field, 32,
                                                 session.renderer, padding=0)
    return {tile: textures[tile][islands[tile]].astype(np.float64) / 255 for tile in textures}


def _painting_session(tmp_path, tiny_config, *overrides):
    # 10x (MLP) and 5x (hash grid) the thesis' learning rates, so that a few dozen steps saturate the colour
    with registered_tiny_layers(tmp_path / "layers"):
        return build_session(tiny_config(tmp_path / "run", "geometry.wear=apron,cap", "camera.num_views=4",
                                         "schedule.low_resolution_steps=0", "schedule.high_resolution=48",
                                         "optim.lr_mlp=0.01", "optim.lr_encoding=0.05", *overrides))


def _paint_the_cap(tmp_path, tiny_config, *overrides) -> tuple[dict, dict, dict]:
    """(tile of each part, mean baked colour of each tile before, after) 40 steps of the red-cap critic."""
    session = _painting_session(tmp_path, tiny_config, *overrides)
    topology = session.prior.topology
    critic = RedOnOneLayer(session.objective, topology, "cap")
    session = dataclasses.replace(session, objective=critic)
    with torch.no_grad():
        before = _bake(session, session.prior_vertices(session.state.coefficients()))
    for step in range(STEPS):
        assert not optimisation_step(session, step).skipped
    assert critic.pixels_seen > STEPS * 20  # the cap was in view: the loss had pixels to score
    with torch.no_grad():
        after = _bake(session, session.prior_vertices(session.state.coefficients()))
    mean = lambda baked: {tile: texels.mean(axis=0) for tile, texels in baked.items()}  # noqa: E731
    return {name: tile for tile, name in topology.tile_names.items()}, mean(before), mean(after)


def test_a_critic_of_the_caps_pixels_alone_paints_the_cap_red_and_leaves_the_house(tmp_path, tiny_config):
    tiles, before, after = _paint_the_cap(tmp_path, tiny_config)
    assert set(tiles) == {"tiny", "apron", "cap"}
    cap = after[tiles["cap"]]
    assert cap[0] > 0.7 and cap[1] < 0.3 and cap[2] < 0.3, f"the cap's mean colour is {cap}, not red"
    for part in ("tiny", "apron"):  # nothing scores them: each keeps its own field's colour, untouched
        shift = np.abs(after[tiles[part]] - before[tiles[part]]).max()
        assert shift < 0.01, f"the {part}'s mean colour moved by {shift:.3f} (max over R, G, B)"


def test_one_field_for_the_whole_figure_paints_the_house_with_the_cap(tmp_path, tiny_config):
    """Why a field per part: with ``appearance.per_part=false`` the cap's pixels redden the house too."""
    tiles, before, after = _paint_the_cap(tmp_path, tiny_config, "appearance.per_part=false")
    cap, house = after[tiles["cap"]], after[tiles["tiny"]]
    assert cap[0] > 0.7, f"the cap's mean colour is {cap}, not red"
    assert house[0] - before[tiles["tiny"]][0] > 0.1, f"the house stayed {house} (was {before[tiles['tiny']]})"


def test_a_layers_pixels_reach_the_body_coefficients_through_the_layers_vertices(tmp_path, tiny_config):
    with registered_tiny_layers(tmp_path / "layers"):
        session = build_session(tiny_config(tmp_path / "run", "geometry.wear=apron,cap", "camera.num_views=4"))
    prior, topology = session.prior, session.prior.topology
    body = prior.num_body_vertices
    views = session.objective.views(0, session.generators, session.prior_vertices(session.state.coefficients()))
    coeffs = session.state.coefficients().detach().requires_grad_(True)
    # a fixed frame and a per-vertex albedo, so no normalisation of the whole mesh (body included) carries a
    # gradient of its own: the albedo field is queried in the shape's own normalised frame (render_views), which
    # leaks 0.5 % of the layer's gradient through the body's vertices
    with torch.no_grad():
        frame = normalization(prior.vertices(coeffs)[0])
    grey = torch.full((topology.num_vertices, 3), 0.6)

    def coefficient_gradient(layer: str, detach_layers: bool) -> torch.Tensor:
        verts = prior.vertices(coeffs)[0]
        if detach_layers:  # the same mesh, the layers' vertices cut from the graph
            verts = torch.cat([verts[:body], verts[body:].detach()])
        rendered = render_views(verts, topology, views.cameras, session.renderer, (48, 48),
                                albedo=grey, background=0.5, light=views.conditions.light,
                                frame=frame)
        mask = interior(part_masks(rendered, topology)[layer])
        assert int(mask.sum()) > 20, f"{layer} covers {int(mask.sum())} pixels"
        (grad,) = torch.autograd.grad(red_loss(rendered.rgb, mask), coeffs)
        return grad

    for layer in ("apron", "cap"):
        through_layer = coefficient_gradient(layer, detach_layers=False)
        assert through_layer.abs().max() > 1e-4, f"{layer}: no gradient reached the coefficients"
        cut = coefficient_gradient(layer, detach_layers=True)
        assert cut.abs().max() < 1e-3 * through_layer.abs().max(), \
            f"{layer}: {cut.tolist()} reached the coefficients without the layer's vertices"
    # and the body's own pixels do move them (the check above is no property of the renderer)
    assert coefficient_gradient("tiny", detach_layers=True).abs().max() > 1e-4


def test_a_dressed_run_has_a_field_per_part_the_body_first_and_a_bare_run_one(tmp_path, tiny_config):
    from morph.render.field import AlbedoField
    from morph.render.part_field import PartAlbedoField

    dressed = _painting_session(tmp_path, tiny_config).state.field
    assert isinstance(dressed, PartAlbedoField) and dressed.part_names == ("tiny", "apron", "cap")
    assert type(build_session(tiny_config(tmp_path / "bare")).state.field) is AlbedoField
