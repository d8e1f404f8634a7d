"""The body's material channels: MPFB2's regions where MakeHuman put them, and occlusion where bodies are dark.

The vertex sets are found by the rig's skin weights and by position, not by index:

* chest / back: vertices led by ``spine02``/``spine03`` within 8 cm of the midline whose normal
  faces front (−y) / back (+y);
* armpits: vertices weighted at least 0.2 to the torso (``spine01``…``spine05``, clavicles) and
  at least 0.2 to the arm (``shoulder01``, ``upperarm01/02``), 3 cm or more below the shoulder joint;
* between the fingers: vertices of one finger (led by one of its ``finger<k>-<1..3>`` bones) within
  12 mm of another finger of the same hand.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch

from morph.config import default_plugin
from morph.protocols import MaterialPrior, material_regions_of
from morph.render.occlusion import vertex_normals, vertex_occlusion
from morph.render.orm import bake_orm

pytest.importorskip("anny")


@pytest.fixture(scope="module")
def body(small_body_prior):
    prior = small_body_prior
    topology = prior.topology
    verts = prior.vertices(torch.zeros(1, prior.num_coefficients))[0]
    names = list(topology.joint_names)
    dense = np.zeros((topology.num_vertices, len(names)))
    joints, weights = topology.skin_joints.numpy(), topology.skin_weights.numpy()
    np.add.at(dense, (np.repeat(np.arange(len(joints)), joints.shape[1]), joints.reshape(-1)), weights.reshape(-1))
    return prior, verts, names, dense


def _weight(names: list[str], dense: np.ndarray, pattern: str) -> np.ndarray:
    return dense[:, [j for j, name in enumerate(names) if re.fullmatch(pattern, name)]].sum(axis=1)


def _vertex_sets(prior, verts: torch.Tensor, names: list[str], dense: np.ndarray) -> dict[str, np.ndarray]:
    v = verts.numpy()
    normals = vertex_normals(verts, prior.topology.triangles).numpy()
    leader = dense.argmax(axis=1)
    spine = np.isin(leader, [names.index("spine02"), names.index("spine03")]) & (np.abs(v[:, 0]) < 0.08)
    joints = prior.joints(torch.zeros(1, prior.num_coefficients))[0].numpy()
    shoulder_z = np.where(v[:, 0] > 0, joints[names.index("shoulder01.L"), 2], joints[names.index("shoulder01.R"), 2])
    armpit = ((_weight(names, dense, r"spine0[1-5]|clavicle\.[LR]") >= 0.2)
              & (_weight(names, dense, r"shoulder01\.[LR]|upperarm0[12]\.[LR]") >= 0.2) & (v[:, 2] < shoulder_z - 0.03))
    finger = np.full(len(v), -1)  # 1..5 left hand, 6..10 right hand
    for j, name in enumerate(names):
        match = re.fullmatch(r"finger([1-5])-[1-3]\.([LR])", name)
        if match:
            finger[leader == j] = int(match.group(1)) + (5 if match.group(2) == "R" else 0)
    between = np.zeros(len(v), dtype=bool)
    for k in set(finger[finger >= 0].tolist()):
        mine = np.nonzero(finger == k)[0]
        same_hand = np.nonzero((finger >= 0) & (finger != k) & ((finger > 5) == (k > 5)))[0]
        distance = np.sqrt(((v[mine][:, None] - v[same_hand][None]) ** 2).sum(-1)).min(axis=1)
        between[mine[distance < 0.012]] = True
    return {"chest": spine & (normals[:, 1] < -0.8), "back": spine & (normals[:, 1] > 0.8), "armpits": armpit,
            "between fingers": between}


def test_regions_come_from_mpfb2_and_lie_where_makehuman_put_them(body):
    prior, _, names, dense = body
    assert isinstance(prior, MaterialPrior)
    regions = material_regions_of(prior)
    values = dict(zip(regions.names, regions.roughness))
    assert values == {"skin": 0.45, "ears": 0.45, "fingernails": 0.25, "genitals": 0.45, "lips": 0.35,
                      "nipple": 0.45, "toenails": 0.25, "eyes": 0.0}  # enhanced_settings / eye_settings
    assert set(regions.metalness) == {0.0}
    topology = prior.topology
    starts = np.concatenate([[0], np.cumsum(topology.polygon_sizes.numpy())[:-1]])
    leader = dense.argmax(axis=1)[topology.polygon_vertices.numpy()[starts]]  # the bone leading each polygon's first corner
    region = regions.polygon_region.numpy()
    for name, bones, least in (("fingernails", r"finger[1-5]-3\.[LR]", 100), ("toenails", r"toe[1-5]-[23]\.[LR]", 40),
                               ("lips", r"head", 100), ("ears", r"head", 300), ("eyes", r"eye\.[LR]", 100)):
        polygons = np.nonzero(region == regions.names.index(name))[0]
        on_bones = np.array([re.fullmatch(bones, names[j]) is not None for j in leader[polygons]])
        assert len(polygons) >= least and on_bones.mean() > 0.9, (name, len(polygons), on_bones.mean())


def test_occlusion_is_darker_in_armpits_and_between_fingers_than_on_chest_and_back(body):
    prior, verts, names, dense = body
    occlusion = vertex_occlusion(verts, prior.topology.triangles, default_plugin("renderer", "torch")).numpy()
    sets = _vertex_sets(prior, verts, names, dense)
    mean = {name: float(occlusion[chosen].mean()) for name, chosen in sets.items()}
    assert all(chosen.sum() >= 50 for chosen in sets.values()), {n: int(c.sum()) for n, c in sets.items()}
    assert min(mean["chest"], mean["back"]) > 0.93, mean  # open skin sees nearly the whole hemisphere
    assert mean["armpits"] < min(mean["chest"], mean["back"]) - 0.1, mean
    assert mean["between fingers"] < min(mean["chest"], mean["back"]) - 0.25, mean


def test_the_body_orm_holds_each_region_value_and_dark_creases(body):
    prior, verts, _, _ = body
    orm = bake_orm(prior, verts, 256, default_plugin("renderer", "torch"), map_resolution=256)
    image = orm[1001]
    assert image.shape == (256, 256, 3)
    roughness = set(np.unique(image[..., 1]).tolist())
    assert {round(v * 255) for v in (0.45, 0.35, 0.25, 0.0)} <= roughness
    assert int(image[..., 2].max()) == 0  # no metal on a body
    assert int(image[..., 0].min()) < 64 < 250 < int(image[..., 0].max())  # closed creases and open skin
