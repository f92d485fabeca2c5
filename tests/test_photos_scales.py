"""The photos_scales test set: a person's image sizes and cameras, the object at any distance and
place, exact ground truth (boxes of the visible mask, K per image, R and t that match the pixels)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drwlc.core.io import read_mask, read_rgb
from drwlc.geometry.boxes import mask_to_box
from drwlc.geometry.intrinsics import intrinsics_from_opencv
from drwlc.geometry.pose6d import Rt_to_pose
from drwlc.geometry.viewpoint import angle_error
from drwlc.testsets.scales import SIZES, ScalesConfig, make_photos_scales_test


@pytest.fixture(scope="module")
def scales(tmp_path_factory):
    out = tmp_path_factory.mktemp("scales") / "photos_scales"
    make_photos_scales_test(ScalesConfig(), 6, out, "racecar/racecar.urdf")
    return out, json.loads((out / "annotations.json").read_text())


def test_images_come_in_both_sizes_each_with_its_own_camera(scales):
    out, doc = scales
    assert {(im["width"], im["height"]) for im in doc["images"]} == set(SIZES)
    fovs = set()
    for im in doc["images"]:
        assert read_rgb(out / im["file_name"]).shape == (im["height"], im["width"], 3)
        intr = intrinsics_from_opencv(im["K"], im["width"], im["height"])
        assert (intr.cx, intr.cy) == (im["width"] / 2, im["height"] / 2)
        expected_f = 0.5 * im["width"] / np.tan(np.radians(im["fov_deg"]) / 2)
        assert intr.fx == pytest.approx(expected_f) and 50.0 <= im["fov_deg"] <= 75.0
        fovs.add(round(im["fov_deg"], 3))
    assert len(fovs) == len(doc["images"])


def test_boxes_are_the_visible_masks_and_poses_match_the_labels(scales):
    out, doc = scales
    images = {im["id"]: im for im in doc["images"]}
    sides = []
    for ann in doc["annotations"]:
        im = images[ann["image_id"]]
        mask = read_mask(out / im["mask_file"])
        assert np.allclose(mask_to_box(mask), ann["bbox"])
        sides.append(max(ann["bbox"][2:]))
        pose = Rt_to_pose(np.reshape(ann["R"], (3, 3)), np.asarray(ann["t"]),
                          intrinsics_from_opencv(im["K"], im["width"], im["height"]))
        assert float(angle_error(pose["theta"], ann["theta"])) < 1e-6 and float(pose["gamma"]) == pytest.approx(
            ann["gamma"])
        assert 0.7 * 1.3 - 1e-9 <= ann["gamma"] <= 5.0 * 1.3 + 1e-9
    assert min(sides) >= ScalesConfig().min_box_px and max(sides) > 2 * min(sides)  # many sizes
