"""Turntable views and contact sheet."""

from __future__ import annotations

import numpy as np
import torch

from morph.render.turntable import TURNTABLE_AZIMUTHS, turntable_sheet, turntable_views


def test_sheet_is_four_views_over_two_rows(renderer, small_mesh):
    verts, topology = small_mesh
    sheet = turntable_sheet(verts, topology, renderer, lambda p: (p + 0.5).clamp(0, 1), size=48)
    assert sheet.size == (4 * 48, 2 * 48) and sheet.mode == "RGB"
    pixels = torch.from_numpy(np.array(sheet)).float()
    top, bottom = pixels[:48], pixels[48:]
    assert (bottom[..., 0] == bottom[..., 1]).all() and (bottom[..., 1] == bottom[..., 2]).all()  # shape: grey
    assert (top[..., 0] != top[..., 2]).any()  # color: the field shows


def test_views_are_front_left_back_right(renderer, small_mesh):
    verts, topology = small_mesh
    assert TURNTABLE_AZIMUTHS == (0.0, 90.0, 180.0, 270.0)
    _, shape = turntable_views(verts, topology, renderer, size=64)
    covered = shape.mean(1) < 0.99  # [4, H, W]: anything darker than the white background
    left, right = covered[1], covered[3]
    assert (left & right.flip(-1)).sum() / (left | right.flip(-1)).sum() > 0.95  # mirror images
    assert (left & left.flip(-1)).sum() / (left | left.flip(-1)).sum() < 0.95  # the nose breaks symmetry
    nose_row = left[: 20].float()  # the head is in the top rows; the nose points to −y = image left
    columns = torch.nonzero(nose_row.any(0)).squeeze(1)
    assert 32 - columns.min() > columns.max() - 32
