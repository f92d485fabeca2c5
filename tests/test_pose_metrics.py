"""6-DoF pose metrics on hand-made meshes and poses with known answers: ADD, ADD-S, recall, 5 deg / 5 cm."""

import numpy as np
import pytest

from drwlc.core.errors import InputError
from drwlc.evaluation.metrics import (
    METRIC_NAMES,
    POSE_METRIC_NAMES,
    add_errors,
    adds_errors,
    deg_cm_accuracy,
    pose_metrics,
    recall_below,
    rotation_errors,
    score,
    translation_errors,
)
from drwlc.formats.coco import CocoBuilder
from drwlc.formats.ply import ObjectMesh
from drwlc.geometry.pose6d import rotation_about

HALF = 0.1  # a cube of side 0.2 m centred on the origin
CORNERS = np.array([[x, y, z] for x in (-HALF, HALF) for y in (-HALF, HALF) for z in (-HALF, HALF)])
CUBE_FACES = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                       [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
CUBE = ObjectMesh(CORNERS, CUBE_FACES)
R0 = rotation_about(np.array([0.0, 0.6, 0.8]), 0.7)
T0 = np.array([0.05, -0.02, 1.5])


def _rz(deg):
    return rotation_about(np.array([0.0, 0.0, 1.0]), np.radians(deg))


def test_add_of_a_translation_offset_is_the_offset():
    offset = np.array([0.0, 0.03, 0.04])  # 5 cm
    assert add_errors(R0, T0 + offset, R0, T0, CORNERS) == pytest.approx(0.05)
    assert adds_errors(R0, T0 + offset, R0, T0, CORNERS)[0] <= 0.05 + 1e-12
    assert translation_errors(T0 + offset, T0) == pytest.approx(0.05)


def test_a_symmetry_turn_costs_add_but_not_add_s():
    # A quarter turn about z maps the cube's corners onto each other: ADD-S is 0. ADD moves each
    # corner (+-a, +-a, z) by |R p - p| = sqrt(2) * sqrt(2) a = 2a.
    r = R0 @ _rz(90.0)
    assert add_errors(r, T0, R0, T0, CORNERS) == pytest.approx(2 * HALF)
    assert adds_errors(r, T0, R0, T0, CORNERS)[0] == pytest.approx(0.0, abs=1e-12)
    assert rotation_errors(r, R0) == pytest.approx(90.0)


def test_cube_diameter_extents_and_surface_points():
    assert CUBE.diameter == pytest.approx(2 * HALF * np.sqrt(3))
    assert np.allclose(CUBE.extents, 2 * HALF)
    pts = CUBE.model_points(500, seed=3)
    assert pts.shape == (500, 3)
    assert np.allclose(np.abs(pts).max(1), HALF)  # every point on a face
    assert np.array_equal(pts, CUBE.model_points(500, seed=3))
    # Evenly spread: each of the 6 faces gets about a sixth.
    faces = np.argmax(np.abs(pts), 1) * 2 + (pts[np.arange(500), np.argmax(np.abs(pts), 1)] > 0)
    assert np.bincount(faces, minlength=6).min() > 500 / 6 * 0.6


def test_recall_and_5deg_5cm_count_misses_as_failures():
    assert recall_below([0.01, 0.02, 0.5], 0.1, n_total=4) == pytest.approx(0.5)
    assert deg_cm_accuracy([1.0, 6.0, 2.0], [0.01, 0.01, 0.06], n_total=4) == pytest.approx(0.25)
    assert recall_below([], 0.1, n_total=0) is None


def _labels_and_results(poses_true, poses_pred, box=(10.0, 10.0, 40.0, 40.0)):
    coco = CocoBuilder()
    results = []
    for (rt, tt), pred in zip(poses_true, poses_pred):
        iid = coco.add_image(f"{len(coco.images)}.png", 100, 100)
        coco.add_annotation(iid, box, 0.0, 0.0, 1.0, R=rt.reshape(-1).tolist(), t=tt.tolist())
        if pred is not None:
            rp, tp = pred
            results.append({"image_id": iid, "category_id": 1, "bbox": list(box), "score": 0.9, "theta": 0.0,
                            "phi": 0.0, "gamma": 1.0, "R": rp.reshape(-1).tolist(), "t": tp.tolist()})
    return coco.to_dict(), results


def test_pose_metrics_on_known_offsets():
    true = [(R0, T0)] * 4
    pred = [(R0, T0 + [0.0, 0.0, 0.01]),  # 1 cm: ADD 0.01, correct everywhere
            (R0 @ _rz(3.0), T0 + [0.02, 0.0, 0.0]),  # 3 deg, 2 cm: within 5/5, ADD just over 0.02
            (R0 @ _rz(90.0), T0),  # the symmetric turn: ADD 0.2 (wrong), ADD-S 0 (right)
            None]  # missed
    labels, results = _labels_and_results(true, pred)
    d = CUBE.diameter
    m = pose_metrics(labels, results, CORNERS, d, symmetric=False)
    assert list(m) == list(POSE_METRIC_NAMES) and m["n_pose"] == 3
    assert m["rot_err_median_deg"] == pytest.approx(3.0)
    assert m["rot_err_mean_deg"] == pytest.approx((0 + 3 + 90) / 3)
    assert m["trans_err_mean"] == pytest.approx(0.03 / 3)
    assert m["trans_err_rel_diameter"] == pytest.approx(0.03 / 3 / d)
    assert m["acc_5deg_5cm"] == pytest.approx(2 / 4)
    # 0.1 x diameter = 0.0346: the first two are within, the turned one and the missed one not.
    add_second = add_errors(R0 @ _rz(3.0), T0 + [0.02, 0, 0], R0, T0, CORNERS)
    assert 0.02 < add_second < 0.1 * d
    assert m["add_recall"] == pytest.approx(2 / 4)
    assert m["add_mean"] == pytest.approx((0.01 + add_second + 0.2) / 3)
    s = pose_metrics(labels, results, CORNERS, d, symmetric=True)
    assert s["add_recall"] == pytest.approx(3 / 4)


def test_score_adds_pose_metrics_only_with_points():
    labels, results = _labels_and_results([(R0, T0)], [(R0, T0)])
    plain = score(labels, results)
    assert list(plain) == list(METRIC_NAMES)
    full = score(labels, results, points=CORNERS, diameter=CUBE.diameter)
    assert list(full) == list(METRIC_NAMES) + list(POSE_METRIC_NAMES)
    assert full["add_recall"] == 1.0 and full["rot_err_mean_deg"] == pytest.approx(0.0, abs=1e-5)
    for r in results:
        del r["R"], r["t"]
    assert all(score(labels, results, CORNERS, CUBE.diameter)[k] is None for k in POSE_METRIC_NAMES)
    with pytest.raises(InputError, match="R and t"):
        pose_metrics(labels, results, CORNERS, CUBE.diameter)
