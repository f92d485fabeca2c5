"""Scoring: COCO AP against pycocotools on hand-made cases, and pose errors."""

import pytest

from drwlc.core.errors import InputError
from drwlc.evaluation.metrics import METRIC_NAMES, coco_ap, match_poses, score
from drwlc.formats.coco import CocoBuilder


def _labels(boxes_per_image, poses=None):
    coco = CocoBuilder()
    k = 0
    for i, boxes in enumerate(boxes_per_image):
        iid = coco.add_image(f"images/{i:06d}.png", 100, 100)
        for b in boxes:
            theta, phi, gamma = poses[k] if poses else (0.0, 0.0, 1.0)
            coco.add_annotation(iid, b, theta, phi, gamma)
            k += 1
    return coco.to_dict()


def _result(image_id, bbox, score=0.9, theta=0.0, phi=0.0, gamma=1.0):
    return {"image_id": image_id, "category_id": 1, "bbox": bbox, "score": score,
            "theta": theta, "phi": phi, "gamma": gamma}


def test_perfect_predictions_score_one():
    boxes = [[[10, 10, 20, 30]], [[50, 40, 30, 30], [5, 5, 10, 10]]]
    poses = [(10.0, 20.0, 1.3), (200.0, 45.0, 1.0), (359.0, 90.0, 2.0)]
    labels = _labels(boxes, poses)
    results = [_result(a["image_id"], a["bbox"], 0.9, a["theta"], a["phi"], a["gamma"]) for a in labels["annotations"]]
    m = score(labels, results)
    assert list(m) == list(METRIC_NAMES)
    assert m["map"] == pytest.approx(1.0) and m["ap50"] == pytest.approx(1.0)
    assert m["found_share"] == 1.0 and m["n_gt"] == 3
    assert m["theta_mean_deg"] == 0.0 and m["gamma_rel_err"] == 0.0


def test_partial_overlap_known_ap():
    # IoU 100 / 150 = 0.667: a hit at IoU thresholds 0.50, 0.55, 0.60, 0.65 only.
    labels = _labels([[[0, 0, 10, 10]]])
    results = [_result(1, [0, 0, 10, 15])]
    ap = coco_ap(labels, results)
    assert ap["ap50"] == pytest.approx(1.0)
    assert ap["ap75"] == pytest.approx(0.0)
    assert ap["map"] == pytest.approx(0.4)


def test_false_positive_ranked_first_halves_ap():
    # Two images, one object each; the top-scored detection is a miss.
    labels = _labels([[[0, 0, 20, 20]], [[50, 50, 20, 20]]])
    results = [_result(1, [60, 60, 20, 20], 0.9), _result(1, [0, 0, 20, 20], 0.8), _result(2, [50, 50, 20, 20], 0.7)]
    ap = coco_ap(labels, results)
    # Ranked: FP, TP, TP -> precision 1/2 at recall 0.5, 2/3 at recall 1; interpolated 2/3 everywhere.
    assert ap["ap50"] == pytest.approx(2 / 3, abs=1e-6)


def test_empty_results_and_stray_ids():
    labels = _labels([[[0, 0, 10, 10]]])
    m = score(labels, [])
    assert m["map"] == 0.0 and m["ap50"] == 0.0 and m["found_share"] == 0.0
    assert m["theta_mean_deg"] is None
    assert score(_labels([[]]), [])["map"] is None
    with pytest.raises(InputError, match="image ids not in the labels"):
        coco_ap(labels, [_result(5, [0, 0, 1, 1])])


def test_pose_errors_wrap_and_best_match():
    labels = _labels([[[0, 0, 40, 40]], [[10, 10, 20, 20]]], poses=[(359.0, 30.0, 1.0), (90.0, 10.0, 2.0)])
    results = [
        _result(1, [0, 0, 40, 40], 0.6, theta=100.0, phi=0.0, gamma=9.0),   # lower score: ignored
        _result(1, [2, 0, 40, 40], 0.9, theta=1.0, phi=33.0, gamma=1.2),    # best, IoU 0.9
        _result(1, [60, 60, 20, 20], 0.99, theta=0.0),                      # highest score but IoU 0
        _result(2, [25, 25, 20, 20], 0.9, theta=90.0, phi=10.0, gamma=2.0),  # IoU 25/775: not found
    ]
    pairs = match_poses(labels, results)
    assert pairs[0][1]["score"] == 0.9 and pairs[1][1] is None
    m = score(labels, results)
    assert m["theta_mean_deg"] == pytest.approx(2.0)   # 359 vs 1: 2 degrees, not 358
    assert m["phi_mean_deg"] == pytest.approx(3.0)
    assert m["gamma_abs_err"] == pytest.approx(0.2)
    assert m["gamma_rel_err"] == pytest.approx(0.2)
    assert m["found_share"] == pytest.approx(0.5) and m["n_found"] == 1


def test_pose_median_and_mean_differ():
    labels = _labels([[[0, 0, 10, 10]], [[0, 0, 10, 10]], [[0, 0, 10, 10]]],
                     poses=[(0.0, 0.0, 1.0)] * 3)
    results = [_result(i + 1, [0, 0, 10, 10], theta=t) for i, t in enumerate([1.0, 2.0, 300.0])]
    m = score(labels, results)
    assert m["theta_median_deg"] == pytest.approx(2.0)
    assert m["theta_mean_deg"] == pytest.approx((1 + 2 + 60) / 3)


def test_topk_recall_counts_a_viewpoint_within_15_degrees():
    from drwlc.evaluation.metrics import topk_recall

    labels = {"images": [{"id": i, "width": 64, "height": 64} for i in (1, 2)], "categories": [{"id": 1}],
              "annotations": [{"id": i, "image_id": i, "category_id": 1, "bbox": [0, 0, 10, 10], "theta": 10.0,
                               "phi": 30.0, "gamma": 1.0} for i in (1, 2)]}
    hyp = lambda t, p: {"theta": t, "phi": p, "gamma": 1.0, "p": 0.1}  # noqa: E731
    flipped = {"image_id": 1, "category_id": 1, "bbox": [0, 0, 10, 10], "score": 0.9, "theta": 190.0, "phi": 30.0,
               "gamma": 1.0}
    plain = {"image_id": 2, "category_id": 1, "bbox": [0, 0, 10, 10], "score": 0.9, "theta": 20.0, "phi": 30.0,
             "gamma": 1.0}
    # Without a key each result's own viewpoint, for every K: flipped is 180 deg off, plain 10.
    assert topk_recall(labels, [flipped, plain], ks=(1,)) == {"top1_recall_15deg": 0.5}
    # Modulo a two-fold symmetry the flipped viewpoint is right.
    assert topk_recall(labels, [flipped, plain], symmetry=2, ks=(1,)) == {"top1_recall_15deg": 1.0}
    assert topk_recall(labels, [])["top1_recall_15deg"] is None
    # The template match's viewpoints are read from their own key, under their own names.
    matched = {**flipped, "template_hypotheses": [hyp(190.0, 30.0), hyp(100.0, 30.0), hyp(12.0, 35.0)]}
    got = topk_recall(labels, [matched, plain], key="template_hypotheses", prefix="template_")
    assert got == {"template_top1_recall_15deg": 0.5, "template_top3_recall_15deg": 1.0,
                   "template_top5_recall_15deg": 1.0}  # plain has none: its own pose for every K
    assert topk_recall(labels, [matched, plain], ks=(1,)) == {"top1_recall_15deg": 0.5}  # no key: its own pose
    templated = {**plain, "template_hypotheses": [hyp(200.0, 30.0), hyp(11.0, 31.0)]}
    got = topk_recall(labels, [flipped, templated], key="template_hypotheses", prefix="template_")
    assert got == {"template_top1_recall_15deg": 0.0, "template_top3_recall_15deg": 0.5,
                   "template_top5_recall_15deg": 0.5}  # flipped has none: its own pose, 180 deg off


def test_ap50_by_size_scores_each_size_alone_as_coco_sizes_objects():
    from drwlc.evaluation.metrics import ap50_by_size

    # One small (20 x 20), one medium (50 x 50), one large (120 x 120) object, an image each.
    labels = _labels([[[10, 10, 20, 20]], [[10, 10, 50, 50]], [[5, 5, 120, 120]]])
    found = [_result(2, [10, 10, 50, 50]), _result(3, [5, 5, 120, 120])]  # the small one missed
    m = ap50_by_size(labels, found)
    assert (m["n_gt_small"], m["n_gt_medium"], m["n_gt_large"], m["n_gt_ge24"]) == (1, 1, 1, 2)
    assert m["ap50_small"] == 0.0 and m["ap50_medium"] == pytest.approx(1.0) and m["ap50_large"] == pytest.approx(1.0)
    assert m["ap50_ge24"] == pytest.approx(1.0)  # of the objects of 24^2 px and more, every one found
    none_small = ap50_by_size(_labels([[[10, 10, 50, 50]]]), [_result(1, [10, 10, 50, 50])])
    assert none_small["ap50_small"] is None and none_small["n_gt_small"] == 0
    assert ap50_by_size(labels, [])["ap50_large"] == 0.0
    assert {f"ap50_{k}" for k in ("small", "medium", "large", "ge24")} <= set(score(labels, found))
