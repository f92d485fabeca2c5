"""Template hypotheses (drwlc.refine.templates): the toy block's viewpoint found from its crop
alone, on white and on a textured background, and refinement rescued from a detection whose
viewpoint is 120 degrees off by a template start."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from drwlc.geometry.boxes import box_iou
from drwlc.geometry.viewpoint import camera_position
from drwlc.refine import Refiner
from drwlc.refine.refiner import starts, template_starts
from drwlc.refine.templates import TemplateBank, jittered_boxes, square_crop
from tests.test_refine import INTR, TRUTH, config, detection, errors, picture, renderer  # noqa: F401


def direction_error(view) -> float:
    a, b = camera_position(view["theta"], view["phi"], 1.0), camera_position(TRUTH["theta"], TRUTH["phi"], 1.0)
    return float(np.degrees(np.arccos(np.clip(a @ b, -1.0, 1.0))))


@pytest.fixture(scope="module")
def bank(renderer):  # noqa: F811
    return TemplateBank.render(renderer, 20.0, 15.0, 24)


def test_the_grid_covers_the_half_sphere_once_at_the_pole(bank):
    assert len(bank.viewpoints) == 6 * 18 + 1  # phi 0..75 every 15 at 18 thetas, then the one top view
    assert np.allclose(bank.weights.sum(1), 1.0, atol=1e-5)


def test_a_square_crop_keeps_the_box_and_replicates_the_edge():
    image = np.zeros((20, 30, 1), np.float32)
    image[5:15, 10:20] = 1.0
    inside = square_crop(image, (10, 5, 10, 10), 10)
    assert inside.shape == (10, 10, 1) and np.allclose(inside, 1.0)
    edge = square_crop(np.dstack([np.tile(np.arange(30, dtype=np.float32), (20, 1))]), (-10, 0, 20, 20), 20)
    assert np.allclose(edge[:, :10, 0], 0.0)  # left of the image: its first column repeated


@pytest.mark.parametrize("background", ["white", "texture"])
def test_the_best_template_is_the_true_viewpoint(renderer, bank, background):  # noqa: F811
    rng = np.random.default_rng(0)
    bg = None if background == "white" else np.clip(0.5 + 0.25 * rng.standard_normal((64, 64, 3)), 0, 1)
    image, box = picture(renderer, bg)
    views = bank.hypotheses(image / 255.0, box, 3, 30.0)
    # The grid is 20 x 15 degrees: the truth (40, 25) is within 10 degrees of a grid point.
    assert direction_error(views[0]) < 12.0, views
    assert views[0]["match"] > 0.8 and views[0]["match"] >= views[1]["match"] >= views[2]["match"]
    for i, a in enumerate(views):  # the hypotheses are the separation apart
        for b in views[i + 1:]:
            cos = camera_position(a["theta"], a["phi"], 1.0) @ camera_position(b["theta"], b["phi"], 1.0)
            assert cos < np.cos(np.radians(30.0))


def test_a_template_start_rescues_a_detection_far_off(renderer):  # noqa: F811
    image, box = picture(renderer)
    det = detection(box, dtheta=120.0, dphi=30.0)
    cfg = config(template_starts=2, template_step=[20.0, 15.0], template_size=24)
    refiner = Refiner(renderer, cfg)
    out = refiner.refine(image / 255.0, det, INTR)
    rot, dth, dph = errors(out)
    assert out.refined and out.start.startswith("template"), out.start
    assert rot < 0.5 and dth < 0.5 and dph < 0.5, (rot, dth, dph)
    # Without the templates the detection's pose is the only start, and it stays far off.
    alone = Refiner(renderer, config(template_starts=0)).refine(image / 255.0, det, INTR)
    assert errors(alone)[0] > 20.0
    matched = refiner.template_match(image / 255.0, det)
    assert len(matched) == 5 and out.as_result()["template_hypotheses"] == matched
    listed = starts(det, INTR, cfg, template_starts(det, matched, cfg))
    assert [n for n, *_ in listed] == ["detection", "template 1", "template 2"]
    # Each start is aligned to a box: the detection's, or with template_box_start the template's own.
    views = [{**v, "box": [v["box"][0] + 3.0, *v["box"][1:]]} for v in template_starts(det, matched, cfg)]
    fixed = dataclasses.replace(cfg, template_box_start=False)
    assert all(b == det["bbox"] for *_, b in starts(det, INTR, fixed, views))
    placed = starts(det, INTR, dataclasses.replace(cfg, template_box_start=True), views)
    assert placed[0][3] == det["bbox"] and [b for *_, b in placed[1:]] == [v["box"] for v in views]
    assert not np.allclose(placed[1][2], starts(det, INTR, fixed, views)[1][2])  # moved to the box's centre
    # A match near the detection's own viewpoint is no new start.
    near = template_starts({**det, "theta": matched[0]["theta"], "phi": matched[0]["phi"]}, matched, cfg)
    assert matched[0] not in near and len(near) == 2
    flipped = {**det, "theta": matched[0]["theta"] + 180.0, "phi": matched[0]["phi"]}
    assert matched[0] in template_starts(flipped, matched, cfg)


def test_jittered_boxes_scale_about_the_centre_and_shift_by_the_larger_side():
    boxes = np.array(jittered_boxes((10.0, 20.0, 40.0, 20.0), (1.2, 1.0, 0.8), 0.1))
    assert len(boxes) == 15 and np.allclose(boxes[0], (10.0, 20.0, 40.0, 20.0))  # the box itself first
    centres = boxes[:, :2] + boxes[:, 2:] / 2
    moves = centres - (30.0, 30.0)
    assert set(np.round(np.abs(moves).max(1), 6)) == {0.0, 4.0}  # 0.1 of the larger side (40)
    assert np.allclose(sorted(set(np.round(boxes[:, 2] / 40.0, 6))), [0.8, 1.0, 1.2])
    assert len(jittered_boxes((0, 0, 5, 5))) == 1


def test_a_loose_box_is_matched_about_a_better_one(renderer, bank):  # noqa: F811
    image, box = picture(renderer)
    x, y, w, h = box
    loose = (x - 0.12 * w, y + 0.1 * h, 1.2 * w, 1.15 * h)  # off-centre and too big, as in clutter
    plain = bank.match(image / 255.0, loose)
    scores, boxes = bank.match(image / 255.0, loose, scales=(0.87, 1.0, 1.15), shift=0.1)
    best = int(np.argmax(scores))
    assert scores[best] > plain[0].max() and np.all(scores >= plain[0] - 1e-6)  # the box itself is one of them
    assert box_iou(boxes[best], box) > box_iou(loose, box) + 0.1
    assert np.allclose(plain[1], loose)
    views = bank.hypotheses(image / 255.0, loose, 3, 30.0, scales=(0.87, 1.0, 1.15), shift=0.1)
    assert direction_error(views[0]) < 12.0 and np.allclose(views[0]["box"], boxes[best], atol=0.01)
