"""Scoring detections with viewpoints: COCO mAP and pose errors.

Used by the learn stage (on held-out renders) and the evaluate stage (on the test
sets). Inputs are a COCO labels dict (`drwlc.coco`) and a COCO results list
({image_id, category_id, bbox, score, theta, phi, gamma}).

`score` returns one flat dict with stable names:

* ``map``, ``ap50``, ``ap75``: COCO box AP over IoU 0.5:0.95, at 0.5 and at 0.75
  (pycocotools' COCOeval, all areas, 100 detections an image);
* pose errors of found objects: for each ground-truth object, the highest-scoring
  prediction of the same category in the same image with IoU >= 0.5
  (`drwlc.boxes.box_iou`) is its detection; over those, ``theta_mean_deg`` /
  ``theta_median_deg`` (wrap-aware, `drwlc.poses.angle_error`), ``phi_mean_deg`` /
  ``phi_median_deg``, ``gamma_abs_err`` / ``gamma_rel_err`` (means of |dg| and
  |dg| / g) and their medians ``gamma_abs_err_median`` / ``gamma_rel_err_median``;
* ``found_share``: the share of ground-truth objects found; ``n_gt``, ``n_found``.

A value that is undefined (no ground truth, or no object found) is None, JSON null.
"""

from __future__ import annotations

import contextlib
import copy
import io

import numpy as np

from drwlc.boxes import box_iou
from drwlc.errors import InputError
from drwlc.poses import angle_error

MATCH_IOU = 0.5
METRIC_NAMES = ("map", "ap50", "ap75", "theta_mean_deg", "theta_median_deg", "phi_mean_deg", "phi_median_deg",
                "gamma_abs_err", "gamma_rel_err", "gamma_abs_err_median", "gamma_rel_err_median",
                "found_share", "n_gt", "n_found")


def cocoeval_ground_truth(labels: dict) -> dict:
    gt = copy.deepcopy({k: labels[k] for k in ("images", "annotations", "categories")})
    for i, ann in enumerate(gt["annotations"]):
        ann.setdefault("id", i + 1)
        ann.setdefault("iscrowd", 0)
        ann.setdefault("area", float(ann["bbox"][2] * ann["bbox"][3]))
    return gt


def accumulated_cocoeval(labels: dict, results: list[dict]):
    """pycocotools' COCOeval of the results against the labels, evaluated and accumulated
    (box IoU, all areas), its console output kept quiet."""
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO()
        gt.dataset = cocoeval_ground_truth(labels)
        gt.createIndex()
        dt = gt.loadRes([{k: r[k] for k in ("image_id", "category_id", "bbox", "score")} for r in results])
        ev = COCOeval(gt, dt, iouType="bbox")
        ev.evaluate()
        ev.accumulate()
    return ev


def coco_ap(labels: dict, results: list[dict]) -> dict:
    """{map, ap50, ap75} of the results against the labels (0 for no results; None for no GT)."""
    if not labels["annotations"]:
        return {"map": None, "ap50": None, "ap75": None}
    if not results:
        return {"map": 0.0, "ap50": 0.0, "ap75": 0.0}
    image_ids = {int(im["id"]) for im in labels["images"]}
    stray = sorted({int(r["image_id"]) for r in results} - image_ids)
    if stray:
        raise InputError(f"results name image ids not in the labels: {stray[:5]}")
    ev = accumulated_cocoeval(labels, results)
    with contextlib.redirect_stdout(io.StringIO()):
        ev.summarize()
    stats = [float(s) for s in ev.stats[:3]]
    return {k: (None if s < 0 else s) for k, s in zip(("map", "ap50", "ap75"), stats)}


def match_poses(labels: dict, results: list[dict], iou_threshold: float = MATCH_IOU) -> list[tuple[dict, dict | None]]:
    """(ground truth, its detection or None) for every annotation (see module docstring)."""
    by_image: dict[int, list[dict]] = {}
    for r in results:
        by_image.setdefault(int(r["image_id"]), []).append(r)
    for preds in by_image.values():
        preds.sort(key=lambda r: -float(r["score"]))
    pairs = []
    for ann in labels["annotations"]:
        preds = [p for p in by_image.get(int(ann["image_id"]), [])
                 if int(p.get("category_id", 1)) == int(ann.get("category_id", 1))]
        best = None
        if preds:
            ious = box_iou(np.asarray([p["bbox"] for p in preds], dtype=np.float64), np.asarray(ann["bbox"]))
            hits = np.nonzero(ious >= iou_threshold)[0]
            best = preds[hits[0]] if hits.size else None  # preds are sorted by score
        pairs.append((ann, best))
    return pairs


def pose_errors(labels: dict, results: list[dict]) -> dict:
    """The pose part of `score`: errors over found objects and the share found."""
    pairs = match_poses(labels, results)
    found = [(a, p) for a, p in pairs if p is not None]
    out: dict = {"n_gt": len(pairs), "n_found": len(found),
                 "found_share": (len(found) / len(pairs)) if pairs else None}
    if not found:
        for k in ("theta_mean_deg", "theta_median_deg", "phi_mean_deg", "phi_median_deg", "gamma_abs_err",
                  "gamma_rel_err", "gamma_abs_err_median", "gamma_rel_err_median"):
            out[k] = None
        return out
    gt = np.array([[a["theta"], a["phi"], a["gamma"]] for a, _ in found], dtype=np.float64)
    pr = np.array([[p["theta"], p["phi"], p["gamma"]] for _, p in found], dtype=np.float64)
    theta = angle_error(pr[:, 0], gt[:, 0])
    phi = np.abs(pr[:, 1] - gt[:, 1])
    g_abs = np.abs(pr[:, 2] - gt[:, 2])
    g_rel = g_abs / gt[:, 2]
    out.update({"theta_mean_deg": float(theta.mean()), "theta_median_deg": float(np.median(theta)),
                "phi_mean_deg": float(phi.mean()), "phi_median_deg": float(np.median(phi)),
                "gamma_abs_err": float(g_abs.mean()), "gamma_rel_err": float(g_rel.mean()),
                "gamma_abs_err_median": float(np.median(g_abs)), "gamma_rel_err_median": float(np.median(g_rel))})
    return out


def score(labels: dict, results: list[dict]) -> dict:
    """All metrics as one flat dict, keys in METRIC_NAMES order."""
    merged = {**coco_ap(labels, results), **pose_errors(labels, results)}
    return {k: merged[k] for k in METRIC_NAMES}
