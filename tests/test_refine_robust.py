"""Refinement's robust parts on test_refine's toy block: the Huber M-estimator, the robust score
and the keep / unrefined rule under it, and the switch margin between starts."""

from __future__ import annotations

import numpy as np
import pytest
from test_refine import INTR, TRUTH, ToyBlock, config, detection, errors, picture, renderer, room_photo, truth_pose  # noqa: F401

from drwlc.refine import Refiner
from drwlc.refine.crop import crop_bounds, crop_level, step
from drwlc.refine.robust import m_cost, m_weights, robust_score

ROBUST = dict(score="robust")


def textured_background(room_photo):  # noqa: F811
    from drwlc.composite.backgrounds import background_crop

    rng = np.random.default_rng(0)
    crops = [background_crop(room_photo, 64, rng, 0.4).astype(np.float64) / 255.0 for _ in range(20)]
    texture = [np.abs(np.diff(c, axis=0)).mean() + np.abs(np.diff(c, axis=1)).mean() for c in crops]
    return crops[int(np.argmax(texture))]


def occluded(image: np.ndarray, box, share: float = 1 / 3) -> tuple[np.ndarray, np.ndarray]:
    """The image with the left `share` of the box covered by a flat magenta occluder, and its mask."""
    x, y, w, h = (int(round(v)) for v in box)
    mask = np.zeros(image.shape[:2], bool)
    mask[y - 2:y + h + 2, x - 2:x + int(round(share * w))] = True
    out = image.copy()
    out[mask] = (200, 60, 190)
    return out, mask


def crop_at(image, box, rays=900):
    bounds = crop_bounds(box, 0.25, INTR.width, INTR.height)
    return crop_level(image / 255.0, bounds, rays, box)


def test_the_huber_estimator_is_least_squares_near_zero_and_linear_beyond_its_scale():
    small, big = np.array([1e-3]), np.array([50.0])
    assert m_cost(small, 1.0) == pytest.approx(0.5e-6, rel=1e-3)
    assert m_weights(small, 1.0)[0] == pytest.approx(1.0, abs=1e-5)
    assert m_weights(big, 1.0)[0] == pytest.approx(1.0 / 50.0)  # an outlier's weight falls as 1 / |r|
    assert m_cost(big, 1.0) == pytest.approx(49.5)


def test_the_robust_score_prefers_the_truth_under_an_occluder_and_other_light(renderer, room_photo):  # noqa: F811
    clean, box = picture(renderer, textured_background(room_photo))
    image, _ = occluded(clean, box)
    image = np.clip(image * np.array([0.7, 0.8, 1.1]) + 20, 0, 255)  # another light's colour and level
    crop = crop_at(image, box, rays=4000)
    refiner = Refiner(renderer, config(**ROBUST))
    pixels = crop.image.reshape(-1, 3)
    scores = []
    for xi in ([0.0] * 6, [0.0, 0.0, 0.1, 0.0, 0.0, 0.0], [0.1, 0.0, 0.0, 0.0, 0.0, 0.0], [0, 0, 0, 0.02, 0, 0]):
        rgb, alpha, _, _ = refiner.render(*step(*truth_pose(), np.array(xi, float)), crop, INTR, jacobian=False)
        scores.append(robust_score(pixels, rgb, alpha, crop.ring.reshape(-1), crop.shape, 0.5))
    assert all(0.0 <= s <= 1.0 for s in scores)
    assert scores[0] > max(scores[1:]), scores


def test_the_keep_rule_under_the_robust_score(renderer, room_photo):  # noqa: F811
    image, box = picture(renderer, textured_background(room_photo))
    det = detection(box, 8.0, 6.0)
    kept = Refiner(renderer, config(**ROBUST)).refine(image / 255.0, det, INTR)
    assert kept.refined and kept.score > kept.start_score and kept.score <= 1.0
    # The start's score is the robust score of the unrefined pose at the finest level.
    refiner = Refiner(renderer, config(**ROBUST))
    from drwlc.refine.refiner import detection_pose

    bounds = crop_bounds(det["bbox"], refiner.cfg.margin, INTR.width, INTR.height)
    finest = crop_level(image / 255.0, bounds, refiner.cfg.rays[-1], det["bbox"])
    start = refiner.evaluate(*detection_pose(det, INTR), finest, INTR, refiner.cfg.blur[-1], jacobian=False)
    assert kept.start_score == pytest.approx(start.score)
    # A gain no robust score reaches (it is at most 1): the unrefined pose stays, flagged.
    dropped = Refiner(renderer, config(**ROBUST, min_gain=1.0)).refine(image / 255.0, det, INTR)
    assert not dropped.refined and dropped.start == "detection" and dropped.score == dropped.start_score
    assert np.allclose(dropped.r, detection_pose(det, INTR)[0])


def test_another_start_replaces_the_detections_only_by_the_switch_margin(renderer):  # noqa: F811
    image, box = picture(renderer)
    # The detection's theta is 180 off: the template match's start is the truth's, and wins on score.
    det = detection(box, 180.0 + 4.0, -3.0)
    cfg = dict(ROBUST, finalist_margin=1.0, finalists=1, template_starts=1, template_step=[20.0, 15.0],
               template_size=24)  # both starts go on
    won = Refiner(renderer, config(**cfg, switch_margin=0.0)).refine(image / 255.0, det, INTR)
    assert won.start == "template 1" and errors(won)[1] < 1.0, (won.start, errors(won))
    names = [c["start"] for c in won.scores["candidates"]]
    assert names == ["detection", "template 1"] and all({"ncc", "robust", "theta"} <= set(c)
                                                     for c in won.scores["candidates"])
    held = Refiner(renderer, config(**cfg, switch_margin=1.0)).refine(image / 255.0, det, INTR)
    assert held.start == "detection" and errors(held)[1] > 90.0  # no score beats another by 1
