"""Confidence intervals of a set's headline numbers: the bootstrap over its images.

A test set is a sample of the images the tool will meet, so each number it gives (AP50, the
theta median, ADD-0.1d) carries the error of that sample. `confidence_intervals` resamples the
set's images with replacement `resamples` times and reports the 2.5th and 97.5th percentiles of
each number over the resamples, as ``<metric>_ci_low`` / ``<metric>_ci_high``: a smaller
refined subset (``refine.subset``) shows its cost as a wider interval.

A resample is a weight a image (how often it was drawn: multinomial counts), so the numbers
are computed from per-image quantities matched once: COCO's detection matches (pycocotools'
``evalImgs``, all areas, 100 detections an image) for AP and mAP, the found objects' errors
(`drwlc.evaluation.metrics.match_poses`) for the medians and ADD-0.1d. With every weight 1 the
numbers are `drwlc.evaluation.metrics.score`'s, to the last digit (tests/test_bootstrap.py).
"""

from __future__ import annotations

import numpy as np

from drwlc.evaluation.metrics import (
    ADD_FRACTION,
    accumulated_cocoeval,
    add_errors,
    adds_errors,
    entry_rt,
    has_Rt,
    match_poses,
    rotation_errors,
)
from drwlc.geometry.viewpoint import angle_error

LEVEL = 0.95
CI_METRICS = ("map", "ap50", "theta_median_deg", "rot_err_median_deg", "add_recall")
RECALL_POINTS = np.linspace(0.0, 1.0, 101)  # COCO's recall thresholds


class DetectionFlags:
    """Each detection's score, image and match at each COCO IoU threshold, and each image's
    count of ground truth (non-ignored), from one COCOeval run."""

    def __init__(self, labels: dict, results: list[dict], image_index: dict[int, int]):
        self.n_images = len(image_index)
        self.gt_per_image = np.zeros(self.n_images)
        scores, images, matched, counted = [], [], [], []
        if results and labels["annotations"]:
            ev = accumulated_cocoeval(labels, results)
            all_area = ev.params.areaRng[0]
            for e in ev.evalImgs:
                if e is None or e["aRng"] != all_area:
                    continue
                i = image_index[int(e["image_id"])]
                self.gt_per_image[i] += float(np.sum(~np.asarray(e["gtIgnore"], dtype=bool)))
                n = len(e["dtScores"])
                if n == 0:
                    continue
                scores += list(e["dtScores"])
                images += [i] * n
                matched.append(np.asarray(e["dtMatches"]).reshape(-1, n) > 0)
                counted.append(~np.asarray(e["dtIgnore"], dtype=bool).reshape(-1, n))
        else:
            for ann in labels["annotations"]:
                self.gt_per_image[image_index[int(ann["image_id"])]] += 1.0
        order = np.argsort(-np.asarray(scores, dtype=np.float64), kind="mergesort")  # as COCOeval.accumulate
        self.images = np.asarray(images, dtype=np.int64)[order]
        n_thr = 10
        self.tp = (np.concatenate(matched, 1) & np.concatenate(counted, 1))[:, order] if matched else \
            np.zeros((n_thr, 0), bool)
        self.fp = (~np.concatenate(matched, 1) & np.concatenate(counted, 1))[:, order] if matched else \
            np.zeros((n_thr, 0), bool)

    def average_precision(self, weights: np.ndarray) -> np.ndarray:
        """(T,) AP at each IoU threshold with image `weights` (N,) (COCO's 101-point interpolation)."""
        n_gt = float(weights @ self.gt_per_image)
        if n_gt <= 0:
            return np.full(self.tp.shape[0], np.nan)
        w = weights[self.images]
        tp, fp = np.cumsum(w * self.tp, axis=1), np.cumsum(w * self.fp, axis=1)  # (T, D)
        if tp.shape[1] == 0:
            return np.zeros(self.tp.shape[0])
        recall = tp / n_gt
        precision = np.maximum.accumulate((tp / (tp + fp + np.spacing(1)))[:, ::-1], axis=1)[:, ::-1]
        # COCO's searchsorted(recall, points, "left") a row: the detections whose recall is below a point
        hits = (recall[:, :, None] < RECALL_POINTS).sum(1)  # (T, 101)
        reached = np.take_along_axis(precision, np.minimum(hits, precision.shape[1] - 1), axis=1)
        return np.where(hits < precision.shape[1], reached, 0.0).mean(1)


def weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    """np.median of `values` each repeated `weights` times (integer weights); nan when empty."""
    keep = weights > 0
    values, weights = values[keep], weights[keep]
    if values.size == 0:
        return float("nan")
    order = np.argsort(values, kind="mergesort")
    values, cum = values[order], np.cumsum(weights[order])
    total = int(cum[-1])
    lo = values[np.searchsorted(cum, (total - 1) // 2 + 1)]
    hi = values[np.searchsorted(cum, total // 2 + 1)]
    return float((lo + hi) / 2.0)


def object_errors(labels: dict, results: list[dict], image_index: dict[int, int], obj=None) -> dict:
    """Per ground-truth object: its image, theta error and rotation error (nan where not found,
    or without a viewpoint / R, t) and whether its ADD(-S) is below 0.1 x the diameter."""
    pairs = match_poses(labels, results)
    n = len(pairs)
    out = {"image": np.array([image_index[int(a["image_id"])] for a, _ in pairs], dtype=np.int64),
           "theta": np.full(n, np.nan), "rot": np.full(n, np.nan), "add_ok": None}
    for k, (a, p) in enumerate(pairs):
        if p is not None and all(key in a for key in ("theta", "phi", "gamma")):
            out["theta"][k] = float(angle_error(p["theta"], a["theta"]))
    found = [k for k, (_, p) in enumerate(pairs) if p is not None]
    if obj is not None and pairs and has_Rt(a for a, _ in pairs) and has_Rt(pairs[k][1] for k in found):
        out["add_ok"] = np.zeros(n)
        if found:
            r_true, t_true = (np.stack(x) for x in zip(*(entry_rt(pairs[k][0]) for k in found)))
            r_pred, t_pred = (np.stack(x) for x in zip(*(entry_rt(pairs[k][1]) for k in found)))
            out["rot"][found] = rotation_errors(r_pred, r_true)
            add = (adds_errors if obj.symmetric else add_errors)(r_pred, t_pred, r_true, t_true, obj.points)
            out["add_ok"][found] = add < ADD_FRACTION * obj.diameter
    return out


def point_estimates(flags: DetectionFlags, errors: dict, weights: np.ndarray) -> dict:
    """The CI_METRICS under image `weights` (all ones: the set's own numbers)."""
    ap = flags.average_precision(weights)
    w = weights[errors["image"]]
    theta, rot = errors["theta"], errors["rot"]
    out = {"map": float(np.mean(ap)), "ap50": float(ap[0]),
           "theta_median_deg": weighted_median(theta[~np.isnan(theta)], w[~np.isnan(theta)]),
           "rot_err_median_deg": weighted_median(rot[~np.isnan(rot)], w[~np.isnan(rot)]),
           "add_recall": float(w @ errors["add_ok"] / w.sum()) if errors["add_ok"] is not None and w.sum() > 0
           else float("nan")}
    return out


def confidence_intervals(labels: dict, results: list[dict], obj=None, resamples: int = 1000, seed: int = 0) -> dict:
    """{<metric>_ci_low, <metric>_ci_high} of CI_METRICS (95%, the bootstrap over images); a
    metric the set does not define (no viewpoints, no R, t) is left out; {} for no resamples."""
    images = [int(im["id"]) for im in labels["images"]]
    if resamples <= 0 or not images:
        return {}
    index = {image_id: i for i, image_id in enumerate(images)}
    flags = DetectionFlags(labels, results, index)
    errors = object_errors(labels, results, index, obj)
    rng = np.random.default_rng(seed)
    draws = rng.multinomial(len(images), np.full(len(images), 1.0 / len(images)), size=resamples).astype(np.float64)
    estimates = [point_estimates(flags, errors, w) for w in draws]
    values = {k: np.array([e[k] for e in estimates]) for k in CI_METRICS}
    out = {}
    tail = 100.0 * (1.0 - LEVEL) / 2.0
    for k, v in values.items():
        v = v[np.isfinite(v)]
        if v.size < resamples:  # undefined on some resamples (or the set): no interval
            continue
        out[f"{k}_ci_low"], out[f"{k}_ci_high"] = (float(x) for x in np.percentile(v, [tail, 100.0 - tail]))
    return out
