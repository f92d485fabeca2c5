"""The bootstrap's intervals: its point estimates are `score`'s, and fewer images widen them."""

import numpy as np
import pytest

from drwlc.evaluation.bootstrap import (
    DetectionFlags,
    confidence_intervals,
    object_errors,
    point_estimates,
    weighted_median,
)
from drwlc.evaluation.metrics import score
from drwlc.evaluation.scoring import ObjectModel
from drwlc.geometry.pose6d import rotation_error_deg


def _rot_z(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def _set(n_images: int = 120, seed: int = 0):
    """Images with 0-2 objects, detections near most of them (with poses off by a few degrees)
    and false positives: labels and results with viewpoints and R, t."""
    rng = np.random.default_rng(seed)
    images = [{"id": i, "width": 128, "height": 128, "file_name": f"{i}.png"} for i in range(1, n_images + 1)]
    anns, results = [], []
    for im in images:
        for _ in range(rng.integers(0, 3)):
            x, y = rng.uniform(0, 80, 2)
            w, h = rng.uniform(10, 40, 2)
            r_true, t_true = _rot_z(rng.uniform(0, 360)), np.array([0.0, 0.0, 1.3])
            anns.append({"id": len(anns) + 1, "image_id": im["id"], "category_id": 1, "bbox": [x, y, w, h],
                         "area": w * h, "iscrowd": 0, "theta": float(rng.uniform(0, 360)), "phi": 30.0, "gamma": 1.3,
                         "R": r_true.reshape(-1).tolist(), "t": t_true.tolist()})
            if rng.uniform() < 0.8:
                off = rng.normal(0, 8)
                results.append({"image_id": im["id"], "category_id": 1, "score": float(rng.uniform()),
                                "bbox": [x + rng.normal(0, 3), y + rng.normal(0, 3), w * rng.uniform(0.8, 1.2), h],
                                "theta": anns[-1]["theta"] + off, "phi": 30.0, "gamma": 1.3,
                                "R": (_rot_z(off) @ r_true).reshape(-1).tolist(),
                                "t": (t_true + rng.normal(0, 0.01, 3)).tolist()})
        if rng.uniform() < 0.3:
            results.append({"image_id": im["id"], "category_id": 1, "bbox": [5.0, 5.0, 20.0, 20.0],
                            "score": float(rng.uniform()), "theta": 0.0, "phi": 0.0, "gamma": 1.0,
                            "R": np.eye(3).reshape(-1).tolist(), "t": [0.0, 0.0, 1.3]})
    labels = {"images": images, "annotations": anns, "categories": [{"id": 1, "name": "object"}]}
    points = np.random.default_rng(1).uniform(-0.1, 0.1, (200, 3))
    return labels, results, ObjectModel(points, diameter=0.3)


def test_every_weight_one_gives_the_sets_own_numbers():
    labels, results, obj = _set()
    index = {int(im["id"]): i for i, im in enumerate(labels["images"])}
    own = point_estimates(DetectionFlags(labels, results, index), object_errors(labels, results, index, obj),
                          np.ones(len(index)))
    want = score(labels, results, obj.points, obj.diameter)
    for key in ("map", "ap50", "theta_median_deg", "rot_err_median_deg", "add_recall"):
        assert own[key] == pytest.approx(want[key], abs=1e-12), key
    assert 0.05 < want["add_recall"] < 0.95 and want["ap50"] > 0.3  # a set that can tell a wrong match


def test_intervals_hold_the_estimate_and_widen_on_fewer_images():
    labels, results, obj = _set(300)
    full = confidence_intervals(labels, results, obj, resamples=400, seed=0)
    want = score(labels, results, obj.points, obj.diameter)
    keep = {int(im["id"]) for im in labels["images"][:40]}
    few_labels = {**labels, "images": labels["images"][:40],
                  "annotations": [a for a in labels["annotations"] if a["image_id"] in keep]}
    few = confidence_intervals(few_labels, [r for r in results if r["image_id"] in keep], obj, resamples=400, seed=0)
    for key in ("map", "ap50", "theta_median_deg", "rot_err_median_deg", "add_recall"):
        lo, hi = full[f"{key}_ci_low"], full[f"{key}_ci_high"]
        assert lo <= want[key] <= hi and lo < hi, key
        assert few[f"{key}_ci_high"] - few[f"{key}_ci_low"] > hi - lo, key


def test_no_resamples_or_no_poses_give_no_interval():
    labels, results, obj = _set(30)
    assert confidence_intervals(labels, results, obj, resamples=0) == {}
    boxes_only = confidence_intervals(labels, results, None, resamples=50)
    assert "ap50_ci_low" in boxes_only and "add_recall_ci_low" not in boxes_only


def test_weighted_median_is_the_median_of_the_repeated_values():
    rng = np.random.default_rng(3)
    for _ in range(50):
        values = rng.normal(size=rng.integers(1, 12))
        weights = rng.integers(0, 4, values.size).astype(float)
        if weights.sum() == 0:
            weights[0] = 1
        assert weighted_median(values, weights) == pytest.approx(np.median(np.repeat(values, weights.astype(int))))


def test_rotation_of_the_toy_poses_is_what_the_theta_offset_says():
    # The toy's detections are turned about the camera axis by their theta error: rot_err == |offset|.
    off = 7.0
    assert float(rotation_error_deg(_rot_z(off) @ _rot_z(20.0), _rot_z(20.0))) == pytest.approx(off)
