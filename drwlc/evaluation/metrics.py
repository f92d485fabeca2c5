"""Scoring detections with viewpoints: COCO mAP and pose errors.

Used by the learn stage (on held-out renders) and the evaluate stage (on the test
sets). Inputs are a COCO labels dict (`drwlc.formats.coco`) and a COCO results list
({image_id, category_id, bbox, score, theta, phi, gamma}).

`score` returns one flat dict with stable names:

* ``map``, ``ap50``, ``ap75``: COCO box AP over IoU 0.5:0.95, at 0.5 and at 0.75
  (pycocotools' COCOeval, all areas, 100 detections an image);
* pose errors of found objects: for each ground-truth object, the highest-scoring
  prediction of the same category in the same image with IoU >= 0.5
  (`drwlc.geometry.boxes.box_iou`) is its detection; over those, ``theta_mean_deg`` /
  ``theta_median_deg`` (wrap-aware, `drwlc.geometry.viewpoint.angle_error`), ``phi_mean_deg`` /
  ``phi_median_deg``, ``gamma_abs_err`` / ``gamma_rel_err`` (means of |dg| and
  |dg| / g) and their medians ``gamma_abs_err_median`` / ``gamma_rel_err_median``;
* ``found_share``: the share of ground-truth objects found; ``n_gt``, ``n_found``;
* with a declared symmetry of the object about its up axis (``capture.symmetry``: n-fold or
  ``"continuous"``, `drwlc.geometry.symmetry.symmetry_period`) also ``theta_sym_mean_deg`` /
  ``theta_sym_median_deg``: the theta error modulo the symmetry
  (`drwlc.geometry.symmetry.symmetric_theta_error`), beside the plain one.

6-DoF pose metrics (`pose_metrics`, ``POSE_METRIC_NAMES``; `score` adds them when given the
object's model points and diameter) for annotations and results that carry the object-to-camera
pose ``R`` (9 numbers, row by row) and ``t`` (3, scene units; `drwlc.geometry`), over the same
matched pairs:

* ``rot_err_mean_deg`` / ``rot_err_median_deg``: geodesic rotation error of found objects;
* ``trans_err_mean`` / ``trans_err_median``: |t_pred - t_true| of found objects (scene units),
  ``trans_err_rel_diameter`` the mean as a share of the object's diameter;
* ``add_mean``: mean ADD of found objects (ADD-S for a symmetric object): the mean distance of
  the model points under the two poses (ADD-S: to the nearest point under the other pose);
* with a declared symmetry ``rot_sym_err_mean_deg`` / ``rot_sym_err_median_deg``: the rotation
  error modulo it (`drwlc.geometry.symmetry.symmetric_rotation_error_deg`);
* ``add_recall``: the share of ground-truth objects whose ADD(-S) is below 0.1 x diameter, and
  ``acc_5deg_5cm`` of those within 5 degrees and 5 cm (0.05 scene units, metres): a missed
  object counts as a failure, as in the pose literature.

Top-K recall (`topk_recall`, evaluate): ``top1_recall_15deg``, the share of found objects whose
viewpoint is within 15 degrees of rotation of the truth, and ``template_top{K}_recall_15deg`` for K
in ``TOPK``, of the refiner's first K ``template_hypotheses`` (the detection's own viewpoint when it
has none): the rotation between the two viewpoints, roll 0, modulo a declared symmetry
(`drwlc.geometry.symmetry.symmetric_rotation_error_deg`).

A value that is undefined (no ground truth, or no object found) is None, JSON null.
"""

from __future__ import annotations

import contextlib
import copy
import io

import numpy as np

from drwlc.core.errors import InputError
from drwlc.geometry.boxes import box_iou
from drwlc.geometry.pose6d import c2w_to_Rt, roll_of, rotation_error_deg
from drwlc.geometry.symmetry import symmetric_rotation_error_deg, symmetric_theta_error, symmetry_period
from drwlc.geometry.viewpoint import angle_error, viewpoint_to_c2w

MATCH_IOU = 0.5
# COCO's object sizes by box area (px^2): small < 32^2 <= medium < 96^2 <= large; and the objects of
# at least 24^2, the smallest a person's photo should be searched for (evaluate.detection.min_object_px).
SIZE_RANGES = {"small": (0.0, 32.0 ** 2), "medium": (32.0 ** 2, 96.0 ** 2), "large": (96.0 ** 2, 1e10),
               "ge24": (24.0 ** 2, 1e10)}
SIZE_METRIC_NAMES = tuple(f"ap50_{name}" for name in SIZE_RANGES) + tuple(f"n_gt_{name}" for name in SIZE_RANGES)
METRIC_NAMES = ("map", "ap50", "ap75", *SIZE_METRIC_NAMES, "theta_mean_deg", "theta_median_deg", "phi_mean_deg",
                "phi_median_deg",
                "gamma_abs_err", "gamma_rel_err", "gamma_abs_err_median", "gamma_rel_err_median",
                "found_share", "n_gt", "n_found")
SYMMETRY_METRIC_NAMES = ("theta_sym_mean_deg", "theta_sym_median_deg")  # with a declared symmetry only


def cocoeval_ground_truth(labels: dict) -> dict:
    gt = copy.deepcopy({k: labels[k] for k in ("images", "annotations", "categories")})
    for i, ann in enumerate(gt["annotations"]):
        ann.setdefault("id", i + 1)
        ann.setdefault("iscrowd", 0)
        ann.setdefault("area", float(ann["bbox"][2] * ann["bbox"][3]))
    return gt


def accumulated_cocoeval(labels: dict, results: list[dict], area_ranges: dict | None = None,
                         iou: float | None = None):
    """pycocotools' COCOeval of the results against the labels, evaluated and accumulated
    (box IoU; COCO's areas and IoU thresholds unless `area_ranges` (name: (lo, hi) px^2) or one
    `iou` are given), its console output kept quiet."""
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO()
        gt.dataset = cocoeval_ground_truth(labels)
        gt.createIndex()
        dt = gt.loadRes([{k: r[k] for k in ("image_id", "category_id", "bbox", "score")} for r in results])
        ev = COCOeval(gt, dt, iouType="bbox")
        if area_ranges is not None:
            ev.params.areaRng = [list(r) for r in area_ranges.values()]
            ev.params.areaRngLbl = list(area_ranges)
        if iou is not None:
            ev.params.iouThrs = np.array([iou])
        ev.evaluate()
        ev.accumulate()
    return ev


def ap50_by_size(labels: dict, results: list[dict]) -> dict:
    """AP at IoU 0.5 of the objects of each size (`SIZE_RANGES`, by box area as COCO sizes them:
    detections and ground truth of other sizes are ignored), and the number of those objects;
    None where a set has no object of a size."""
    counts = {name: sum(lo <= a["bbox"][2] * a["bbox"][3] < hi for a in labels["annotations"])
              for name, (lo, hi) in SIZE_RANGES.items()}
    out = {f"n_gt_{name}": int(n) for name, n in counts.items()}
    if not labels["annotations"]:
        return {**{f"ap50_{name}": None for name in SIZE_RANGES}, **out}
    if not results:
        return {**{f"ap50_{name}": (0.0 if counts[name] else None) for name in SIZE_RANGES}, **out}
    ev = accumulated_cocoeval(labels, results, SIZE_RANGES, MATCH_IOU)
    for a, name in enumerate(SIZE_RANGES):
        p = ev.eval["precision"][0, :, :, a, -1]  # (recall, category) at 100 detections an image
        p = p[p > -1]
        out[f"ap50_{name}"] = float(p.mean()) if counts[name] and p.size else None
    return out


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


def pose_errors(labels: dict, results: list[dict], symmetry=None) -> dict:
    """The pose part of `score`: errors over found objects and the share found (and the theta
    error modulo a declared `symmetry`, see the module docstring)."""
    pairs = match_poses(labels, results)
    found = [(a, p) for a, p in pairs if p is not None]
    out: dict = {"n_gt": len(pairs), "n_found": len(found),
                 "found_share": (len(found) / len(pairs)) if pairs else None}
    # A user's own images may carry boxes alone: pose errors over the annotations with a viewpoint.
    found = [(a, p) for a, p in found if all(k in a for k in ("theta", "phi", "gamma"))]
    symmetric = symmetry_period(symmetry) is not None
    if not found:
        for k in ("theta_mean_deg", "theta_median_deg", "phi_mean_deg", "phi_median_deg", "gamma_abs_err",
                  "gamma_rel_err", "gamma_abs_err_median", "gamma_rel_err_median") + (
                      SYMMETRY_METRIC_NAMES if symmetric else ()):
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
    if symmetric:
        theta_sym = symmetric_theta_error(pr[:, 0], gt[:, 0], symmetry)
        out.update({"theta_sym_mean_deg": float(theta_sym.mean()), "theta_sym_median_deg": float(np.median(theta_sym))})
    return out


# The rotation error median of the found objects by the camera's true roll (|roll|, degrees) and by
# the object's visible share (an annotation's visible_fraction): (name, low, high) a bin.
ROLL_BINS = (("0_15", 0.0, 15.0), ("15_30", 15.0, 30.0), ("30up", 30.0, 181.0))
VISIBLE_BINS = (("90up", 0.9, 1.01), ("60_90", 0.6, 0.9), ("0_60", 0.0, 0.6))
BIN_METRIC_NAMES = tuple(f"rot_err_median_roll_{b}_deg" for b, _, _ in ROLL_BINS) + \
    tuple(f"rot_err_median_visible_{b}_deg" for b, _, _ in VISIBLE_BINS)
POSE_METRIC_NAMES = ("rot_err_mean_deg", "rot_err_median_deg", "trans_err_mean", "trans_err_median",
                     "trans_err_rel_diameter", "add_mean", "add_recall", "acc_5deg_5cm", "n_pose") + BIN_METRIC_NAMES
SYMMETRY_POSE_METRIC_NAMES = ("rot_sym_err_mean_deg", "rot_sym_err_median_deg")  # with a declared symmetry only
ADD_FRACTION = 0.1  # ADD(-S) counts as correct below this x the object's diameter
DEG_LIMIT, DIST_LIMIT = 5.0, 0.05  # 5 degrees, 5 cm in metres (scene units)


def entry_rt(entry: dict) -> tuple[np.ndarray, np.ndarray]:
    """An annotation's or a result's rotation R (3, 3) and translation t (3,), float64."""
    return (np.asarray(entry["R"], dtype=np.float64).reshape(3, 3),
            np.asarray(entry["t"], dtype=np.float64).reshape(3))


def has_Rt(entries) -> bool:
    """True when every entry (annotation or result) carries R and t."""
    return all("R" in e and "t" in e for e in entries)


def rotation_errors(r_pred, r_true) -> np.ndarray:
    """Geodesic angles in degrees between rotation matrices (..., 3, 3)."""
    return rotation_error_deg(r_pred, r_true)


def translation_errors(t_pred, t_true) -> np.ndarray:
    """|t_pred - t_true| (...,) of translations (..., 3)."""
    return np.linalg.norm(np.asarray(t_pred, dtype=np.float64) - np.asarray(t_true, dtype=np.float64), axis=-1)


def transform_points(points, r, t) -> np.ndarray:
    """R x + t for points (P, 3) and poses R (..., 3, 3), t (..., 3): (..., P, 3)."""
    r, t = np.asarray(r, dtype=np.float64), np.asarray(t, dtype=np.float64)
    return np.asarray(points, dtype=np.float64) @ np.swapaxes(r, -1, -2) + t[..., None, :]


def add_errors(r_pred, t_pred, r_true, t_true, points) -> np.ndarray:
    """ADD (...,): the mean distance between each model point under the two poses."""
    d = transform_points(points, r_pred, t_pred) - transform_points(points, r_true, t_true)
    return np.linalg.norm(d, axis=-1).mean(-1)


def adds_errors(r_pred, t_pred, r_true, t_true, points) -> np.ndarray:
    """ADD-S (N,): the mean distance from each model point under the true pose to the nearest
    model point under the predicted pose (for symmetric objects)."""
    from scipy.spatial import cKDTree

    pred = transform_points(points, r_pred, t_pred).reshape(-1, len(points), 3)
    true = transform_points(points, r_true, t_true).reshape(-1, len(points), 3)
    return np.array([cKDTree(p).query(q, k=1)[0].mean() for p, q in zip(pred, true)])


def recall_below(errors, threshold: float, n_total: int) -> float | None:
    """The share of `n_total` objects whose error is below `threshold` (unlisted objects, i.e.
    missed ones, count as failures); None when there is no object."""
    if n_total <= 0:
        return None
    return float(np.sum(np.asarray(errors) < threshold) / n_total)


def deg_cm_accuracy(rot_err_deg, trans_err, n_total: int, deg: float = DEG_LIMIT,
                    dist: float = DIST_LIMIT) -> float | None:
    """The share of `n_total` objects within `deg` degrees and `dist` scene units (5 deg / 5 cm)."""
    if n_total <= 0:
        return None
    ok = (np.asarray(rot_err_deg) < deg) & (np.asarray(trans_err) < dist)
    return float(ok.sum() / n_total)


def binned_medians(rot: np.ndarray, anns: list[dict], r_true: np.ndarray, t_true: np.ndarray) -> dict:
    """The rotation errors' medians (BIN_METRIC_NAMES) by the true camera roll (`roll_of`) and by
    the visible share; None for an empty bin."""
    roll = np.abs(np.degrees([roll_of(r, t)[0] for r, t in zip(r_true, t_true)]))
    visible = np.array([float(a.get("visible_fraction", 1.0)) for a in anns])
    out = {}
    for kind, value, bins in (("roll", roll, ROLL_BINS), ("visible", visible, VISIBLE_BINS)):
        for name, lo, hi in bins:
            inside = (value >= lo) & (value < hi)
            out[f"rot_err_median_{kind}_{name}_deg"] = float(np.median(rot[inside])) if inside.any() else None
    return out


def pose_metrics(labels: dict, results: list[dict], points, diameter: float, symmetric: bool = False,
                 symmetry=None) -> dict:
    """The 6-DoF pose metrics (POSE_METRIC_NAMES, see the module docstring) of results against
    labels whose annotations and results carry R and t; `points` (P, 3) are the object's model
    points and `diameter` its diameter, both in scene units (`drwlc.formats.ply.ObjectMesh`); ADD-S
    when `symmetric`, and the rotation error modulo a declared `symmetry` too."""
    pairs = match_poses(labels, results)
    found = [(a, p) for a, p in pairs if p is not None]
    declared = symmetry_period(symmetry) is not None
    out: dict = {k: None for k in POSE_METRIC_NAMES + (SYMMETRY_POSE_METRIC_NAMES if declared else ())}
    out["n_pose"] = len(found)
    if not pairs:
        return out
    if not has_Rt(a for a, _ in pairs) or not has_Rt(p for _, p in found):
        raise InputError("pose metrics: every annotation and every matched result needs R and t")
    if found:
        r_true, t_true = (np.stack(x) for x in zip(*(entry_rt(a) for a, _ in found)))
        r_pred, t_pred = (np.stack(x) for x in zip(*(entry_rt(p) for _, p in found)))
        rot = rotation_errors(r_pred, r_true)
        trans = translation_errors(t_pred, t_true)
        add = (adds_errors if symmetric else add_errors)(r_pred, t_pred, r_true, t_true, points)
        out.update({"rot_err_mean_deg": float(rot.mean()), "rot_err_median_deg": float(np.median(rot)),
                    "trans_err_mean": float(trans.mean()), "trans_err_median": float(np.median(trans)),
                    "trans_err_rel_diameter": float(trans.mean() / diameter), "add_mean": float(add.mean())})
        out.update(binned_medians(rot, [a for a, _ in found], r_true, t_true))
        if declared:
            rot_sym = symmetric_rotation_error_deg(r_pred, r_true, symmetry)
            out.update({"rot_sym_err_mean_deg": float(rot_sym.mean()),
                        "rot_sym_err_median_deg": float(np.median(rot_sym))})
    else:
        rot = trans = add = np.zeros(0)
    out["add_recall"] = recall_below(add, ADD_FRACTION * diameter, len(pairs))
    out["acc_5deg_5cm"] = deg_cm_accuracy(rot, trans, len(pairs))
    return out


def score(labels: dict, results: list[dict], points=None, diameter: float | None = None,
          symmetric: bool = False, symmetry=None) -> dict:
    """All metrics as one flat dict, keys in METRIC_NAMES order (then SYMMETRY_METRIC_NAMES with
    a declared `symmetry`); with the object's model `points` and `diameter` also the
    POSE_METRIC_NAMES of `pose_metrics` (None each when the annotations or results carry no R, t)."""
    merged = {**coco_ap(labels, results), **ap50_by_size(labels, results), **pose_errors(labels, results, symmetry)}
    names = METRIC_NAMES + (SYMMETRY_METRIC_NAMES if symmetry_period(symmetry) is not None else ())
    out = {k: merged[k] for k in names}
    if points is not None:
        if diameter is None:
            raise ValueError("score: points need the object's diameter")
        if has_Rt(labels["annotations"]) and has_Rt(results):
            out.update(pose_metrics(labels, results, points, diameter, symmetric, symmetry))
        else:
            names = POSE_METRIC_NAMES + (SYMMETRY_POSE_METRIC_NAMES if symmetry_period(symmetry) is not None else ())
            out.update({k: None for k in names})
    return out


TOPK = (1, 3, 5)
TOPK_DEG = 15.0


def viewpoint_rotation(theta, phi) -> np.ndarray:
    """Object-to-camera rotations (..., 3, 3) of viewpoints (degrees) seen centred, roll 0."""
    return c2w_to_Rt(viewpoint_to_c2w(np.asarray(theta, np.float64), np.asarray(phi, np.float64), 1.0))[0]


def topk_recall(labels: dict, results: list[dict], symmetry=None, ks=TOPK, limit: float = TOPK_DEG,
                key: str | None = None, prefix: str = "") -> dict:
    """``{prefix}top{K}_recall_15deg`` for each K of `ks` over the found objects (None when none is
    found), of the viewpoints each result lists under `key` (its own theta, phi when none, or with
    no `key`)."""
    found = [(a, p) for a, p in match_poses(labels, results) if p is not None]
    names = [f"{prefix}top{k}_recall_{limit:g}deg" for k in ks]
    if not found:
        return dict.fromkeys(names)
    depth = max(ks)
    # Each found object's first `depth` hypotheses, padded with its last so every row has `depth`.
    hyps = []
    for _, p in found:
        h = [(float(x["theta"]), float(x["phi"])) for x in (p.get(key) if key else None) or []][:depth]
        h = h or [(float(p["theta"]), float(p["phi"]))]
        hyps.append(h + [h[-1]] * (depth - len(h)))
    h = np.asarray(hyps)                                                       # (n, depth, 2)
    truth = np.asarray([[float(a["theta"]), float(a["phi"])] for a, _ in found])  # (n, 2)
    err = symmetric_rotation_error_deg(viewpoint_rotation(h[..., 0], h[..., 1]),
                                       viewpoint_rotation(truth[:, None, 0], truth[:, None, 1]), symmetry)
    hit = np.minimum.accumulate(err, axis=1) <= limit                         # (n, depth)
    return {name: float(hit[:, k - 1].mean()) for name, k in zip(names, ks)}
