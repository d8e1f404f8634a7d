"""A toy critic paints one layer (issue #30, "Checked by"): the tiny house wearing the tiny apron and cap.

The critic is an :class:`~morph.run.objective.Objective` plugged into the engine's own session and step
(:func:`morph.run.session.build_session` with ``geometry.wear=apron,cap``, then
:func:`morph.run.step.optimisation_step`): it takes the views of the run's own SDS objective and, as its loss,
rewards red on the cap's pixels only — a per-pixel part mask from the rasterizer's triangle ids
(triangle -> polygon -> UDIM tile -> part, the tile a dressed prior gives each layer) — and holds every
other part to its starting colour (a frozen copy of the field, at random points of their triangles). After
40 AdamW steps the baked cap tile is red and the house's own tile barely moves; and a loss on a layer's
pixels reaches the body's coefficients through the layer's vertices only.

Why the hold: with nothing at all scored outside the cap, the same 40 steps turned the house's tile as red as
the cap (its mean colour moved by 0.49): the albedo field is one function of position over the whole mesh, its
MLP and coarse levels move everywhere (docs/guides/assets.md, "Painting one layer"). A critic that scores
every pixel, as SDS does, is what keeps the rest; the hold stands in for it.
"""

from __future__ import annotations

import copy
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
#: how much more a change of the other parts' colour costs than the cap's distance to red
ANCHOR_WEIGHT = 10.0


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


#: points the anchor holds per triangle of the other parts, drawn afresh each step (the hash grid is free between them)
SAMPLES_PER_TRIANGLE = 256


class RedOnOneLayer:
    """The run's own views; loss = squared distance to pure red over ``layer``'s pixels.

    ``anchor`` (None: nothing else is scored) is a frozen copy of the run's ``field`` that the other parts are
    held to: the squared difference between ``field`` and ``anchor`` at fixed points of every other part's triangles, in the
    render's own normalised frame — what a critic that scores every pixel (SDS) does to the rest of the figure.
    """

    def __init__(self, views_from, topology, layer: str, field=None, anchor=None) -> None:
        self.views_from, self.topology, self.layer, self.field, self.anchor = views_from, topology, layer, field, anchor
        self.uses_background_field = views_from.uses_background_field
        self.pixels_seen = 0
        self.generator = torch.Generator().manual_seed(0)
        tile = {name: number for number, name in topology.tile_names.items()}[layer]
        uvs = topology.uvs[topology.triangle_uvs].mean(dim=1)
        triangle_tile = 1001 + torch.floor(uvs[:, 0]).long() + 10 * torch.floor(uvs[:, 1]).long()
        self.others = topology.triangles[triangle_tile != tile]

    def views(self, step, generators, verts_world):
        self.verts_world = verts_world
        return self.views_from.views(step, generators, verts_world)

    def loss(self, rendered, views, step, generators) -> StepLoss:
        mask = part_masks(rendered, self.topology)[self.layer]
        self.pixels_seen += int(mask.sum())
        loss = red_loss(rendered.rgb, mask)
        if self.anchor is not None:
            center, scale = rendered.object_center.reshape(-1, 3)[0], rendered.object_scale.reshape(-1)[0]
            bary = -torch.log(torch.rand(len(self.others), SAMPLES_PER_TRIANGLE, 3, generator=self.generator))
            bary = bary / bary.sum(dim=2, keepdim=True)  # uniform on each triangle
            points = torch.einsum("tsc,tcd->tsd", bary, self.verts_world[self.others]).reshape(-1, 3)
            points = (points - center) / scale
            with torch.no_grad():
                held = self.anchor(points)
            loss = loss + ANCHOR_WEIGHT * ((self.field(points) - held) ** 2).sum(dim=1).mean()
        return StepLoss(loss=loss, t=[])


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


def _painting_session(tmp_path, tiny_config):
    # 10x (MLP) and 5x (hash grid) the thesis' learning rates, so that a few dozen steps saturate the colour
    with registered_tiny_layers(tmp_path / "layers"):
        return build_session(tiny_config(tmp_path / "run", "geometry.wear=apron,cap", "camera.num_views=4",
                                         "schedule.low_resolution_steps=0", "schedule.high_resolution=48",
                                         "optim.lr_mlp=0.01", "optim.lr_encoding=0.05"))


def test_a_critic_of_the_caps_pixels_paints_the_cap_red_and_leaves_the_house(tmp_path, tiny_config):
    session = _painting_session(tmp_path, tiny_config)
    topology = session.prior.topology
    tiles = {name: tile for tile, name in topology.tile_names.items()}
    assert set(tiles) == {"tiny", "apron", "cap"}
    anchor = copy.deepcopy(session.state.field).requires_grad_(False)
    critic = RedOnOneLayer(session.objective, topology, "cap", session.state.field, anchor)
    session = dataclasses.replace(session, objective=critic)
    with torch.no_grad():
        before = _bake(session, session.prior_vertices(session.state.coefficients()))
    for step in range(STEPS):
        assert not optimisation_step(session, step).skipped
    assert critic.pixels_seen > STEPS * 20  # the cap was in view: the loss had pixels to score
    with torch.no_grad():
        after = _bake(session, session.prior_vertices(session.state.coefficients()))
    cap = after[tiles["cap"]].mean(axis=0)
    assert cap[0] > 0.7 and cap[1] < 0.3 and cap[2] < 0.3, f"the cap's mean colour is {cap}, not red"
    # the house's own tile (walls, floor) is only held; the field is one function of 3D position, and the walls'
    # tops lie 2 cm under the cap's brim: measured 0.004-0.009 (max over R, G, B of the tile's mean colour shift)
    body_shift = np.abs(after[tiles["tiny"]].mean(axis=0) - before[tiles["tiny"]].mean(axis=0)).max()
    assert body_shift < 0.03, f"the house's mean colour moved by {body_shift:.3f}"
    apron_shift = np.abs(after[tiles["apron"]].mean(axis=0) - before[tiles["apron"]].mean(axis=0)).max()
    assert apron_shift < 0.03, f"the apron's mean colour moved by {apron_shift:.3f}"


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
