"""The body prior's 52 facial expressions (anny's) are ARKit's blend shapes under ARKit's exact names,
with "Left" on the subject's left (+x), as a face capture expects."""

from __future__ import annotations

import torch

from morph.rigs.arkit import ARKIT_BLENDSHAPES, arkit_coverage


def test_the_expressions_are_arkits_52_exact_names(small_body_prior):
    names = small_body_prior.topology.expression_names
    assert sorted(names) == sorted(ARKIT_BLENDSHAPES)  # exact camelCase, every one, no others
    assert arkit_coverage(names) == (list(ARKIT_BLENDSHAPES), [])


def test_left_is_the_subjects_left(small_body_prior):
    topology = small_body_prior.topology
    mean = small_body_prior.vertices(torch.zeros(1, small_body_prior.num_coefficients))[0].double()
    for name in ("eyeBlinkLeft", "mouthSmileLeft", "browOuterUpLeft", "cheekSquintLeft", "noseSneerLeft"):
        for side, sign in ((name, 1), (name[:-4] + "Right", -1)):
            delta = topology.expression_deltas[topology.expression_names.index(side)].double()
            weight = delta.norm(dim=1) / delta.norm(dim=1).sum()
            assert sign * float((weight * mean[:, 0]).sum()) > 0.01, side  # the face looks toward -y: left is +x
