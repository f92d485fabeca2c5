"""Rolled test sets: the turned image and the pose that goes with it agree exactly, and roll and
visibility bins in the pose metrics."""

from __future__ import annotations

import numpy as np
import pytest

from drwlc.evaluation.metrics import binned_medians
from drwlc.geometry.intrinsics import Intrinsics
from drwlc.geometry.pose6d import pose_to_Rt, roll_of
from drwlc.testsets.rolled import rolled_set

INTR = Intrinsics(96, 96, 110.0, 110.0, 48.0, 48.0)
POINTS = np.array([[0.1, 0.0, 0.0], [0.0, 0.15, 0.0], [0.0, 0.0, 0.1], [-0.1, -0.05, 0.05]])


def project(points, r, t):
    cam = points @ r.T + t
    return np.stack([INTR.fx * cam[:, 0] / cam[:, 2] + INTR.cx, INTR.fy * cam[:, 1] / cam[:, 2] + INTR.cy], -1)


def dots(uv, size=96):
    """A mask with a 3 x 3 dot at each (u, v) (continuous pixels)."""
    mask = np.zeros((size, size), bool)
    for u, v in uv:
        i, j = int(np.floor(v)), int(np.floor(u))
        mask[i - 1:i + 2, j - 1:j + 2] = True
    return mask


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_rolled_image_shows_the_object_where_its_rolled_pose_projects(seed):
    r, t = pose_to_Rt(30.0, 40.0, 1.2, 0.0, 52.0, 45.0, INTR)
    mask = dots(project(POINTS, r, t))
    image = np.repeat(mask[..., None] * np.uint8(255), 3, -1)
    labels = {"images": [{"id": 1, "width": 96, "height": 96, "K": INTR.opencv_matrix().tolist()}],
              "annotations": [{"id": 1, "image_id": 1, "bbox": [0, 0, 1, 1], "R": r.reshape(-1).tolist(),
                               "t": t.tolist(), "visible_fraction": 1.0}]}
    images, out, rolls = rolled_set([image], labels, {1: mask}, 45.0, seed)
    ann = out["annotations"][0]
    r2, t2 = np.reshape(ann["R"], (3, 3)), np.asarray(ann["t"])
    assert abs(rolls[0]) > 1.0 and ann["roll"] == rolls[0]
    # The rolled image's dots sit where the rolled pose projects the points.
    for u, v in project(POINTS, r2, t2):
        assert images[0][int(np.floor(v)), int(np.floor(u)), 0] > 100, (u, v)
    assert abs(abs(np.degrees(roll_of(r2, t2)[0])) - abs(rolls[0])) < 3.0
    assert np.isclose(np.linalg.norm(t2), np.linalg.norm(t))


def test_binned_medians_split_the_errors_by_roll_and_by_visible_share():
    rolls = [0.0, 20.0, 40.0, -35.0]
    poses = [pose_to_Rt(30.0, 40.0, 1.2, roll, 48.0, 48.0, INTR) for roll in rolls]
    anns = [{"visible_fraction": v} for v in (1.0, 0.95, 0.7, 0.3)]
    out = binned_medians(np.array([1.0, 2.0, 3.0, 5.0]), anns, np.stack([p[0] for p in poses]),
                         np.stack([p[1] for p in poses]))
    assert out["rot_err_median_roll_0_15_deg"] == 1.0 and out["rot_err_median_roll_15_30_deg"] == 2.0
    assert out["rot_err_median_roll_30up_deg"] == 4.0
    assert out["rot_err_median_visible_90up_deg"] == 1.5 and out["rot_err_median_visible_0_60_deg"] == 5.0
