"""Scoring a model on a set: its results, COCO metrics, pose and 6-DoF errors, and its refined poses.

Metrics are named as `drwlc.evaluation.metrics.score` names them, plus ``images_per_s``; with a
declared symmetry of the object (``capture.symmetry``) also the theta and rotation errors modulo
it (``theta_sym_*``, ``rot_sym_err_*``) beside the plain ones, and ADD-S for ADD.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drwlc.detr.multiscale import MultiScaleConfig, detect_images
from drwlc.evaluation.metrics import accumulated_cocoeval, match_poses, score, topk_recall
from drwlc.evaluation.sets import EvalSet, set_intrinsics
from drwlc.geometry.symmetry import symmetric_theta_error, symmetry_period
from drwlc.geometry.viewpoint import angle_error


def evaluate_model(model, eval_set: EvalSet, score_threshold: float, top_k: int, obj: "ObjectModel | None" = None,
                   fov_deg: float = 40.0, symmetry=None, detection: MultiScaleConfig = MultiScaleConfig(),
                   resamples: int = 0) -> tuple[dict, list[dict]]:
    """(metrics, results) of one model on one set, detected at each image's own resolution
    (`detection`; 6-DoF metrics too with the object's model `obj`; errors modulo a declared
    `symmetry` too; `resamples` > 0: the bootstrap's intervals, `scored`); throughput is
    measured on the set (``ms_per_image``)."""
    ids = [int(im["id"]) for im in eval_set.labels["images"]]
    start = time.perf_counter()
    results = detect_images(model, eval_set.images, detection, score_threshold, top_k, ids)
    elapsed = time.perf_counter() - start
    metrics = {**scored(eval_set, results, model, obj, fov_deg, symmetry, resamples),
               **topk_recall(eval_set.labels, results, symmetry, ks=(1,))}
    metrics["images_per_s"] = len(eval_set.images) / elapsed if elapsed > 0 else None
    metrics["ms_per_image"] = 1000.0 * elapsed / len(eval_set.images) if eval_set.images else None
    return metrics, results


def precision_recall(labels: dict, results: list[dict], iou: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """COCO's interpolated precision at 101 recall points for one IoU threshold."""
    recall = np.linspace(0, 1, 101)
    if not results or not labels["annotations"]:
        return recall, np.zeros_like(recall)
    ev = accumulated_cocoeval(labels, results)
    t = int(np.argmin(np.abs(ev.params.iouThrs - iou)))
    precision = ev.eval["precision"][t, :, :, 0, -1]  # (recall, category), all areas, 100 dets
    precision = np.where(precision < 0, np.nan, precision)
    with np.errstate(invalid="ignore"):
        precision = np.nan_to_num(np.nanmean(precision, axis=1), nan=0.0)
    return recall, precision


def pose_error_rows(model_name: str, eval_set: EvalSet, results: list[dict], symmetry=None) -> list[dict]:
    """One row a found object: its true pose and the pose errors (for plots); with a declared
    `symmetry` also the theta error modulo it (``theta_sym_err``)."""
    rows = []
    for ann, det in match_poses(eval_set.labels, results):
        if det is None:
            continue
        row = {"model": model_name, "set": eval_set.name, "theta": ann["theta"], "phi": ann["phi"],
               "gamma": ann["gamma"],
               "theta_err": float(angle_error(det["theta"], ann["theta"])),
               "phi_err": abs(det["phi"] - ann["phi"]),
               "gamma_rel_err": abs(det["gamma"] - ann["gamma"]) / ann["gamma"]}
        if symmetry_period(symmetry) is not None:
            row["theta_sym_err"] = float(symmetric_theta_error(det["theta"], ann["theta"], symmetry))
        rows.append(row)
    return rows


@dataclass
class ObjectModel:
    """The object's model points (P, 3) and diameter, scene units, for the 6-DoF metrics."""

    points: np.ndarray
    diameter: float
    symmetric: bool = False


def load_object_model(test: Path, symmetric: bool = False) -> ObjectModel | None:
    """The mesh the testsets stage wrote in BOP layout (`models/`, millimetres), or None when
    there is none (a real capture: no exact model, no 6-DoF metrics); `symmetric`: score
    ADD-S (a declared symmetry)."""
    from drwlc.formats.bop import DEFAULT_OBJ_ID, MM_PER_UNIT, obj_name, read_models_info
    from drwlc.formats.ply import read_ply

    models = Path(test) / "models"
    if not (models / "models_info.json").is_file():
        return None
    info = read_models_info(models / "models_info.json")[DEFAULT_OBJ_ID]
    mesh = read_ply(models / f"{obj_name(DEFAULT_OBJ_ID)}.ply").scaled(1.0 / MM_PER_UNIT)
    return ObjectModel(np.unique(mesh.vertices, axis=0), float(info["diameter"]) / MM_PER_UNIT, symmetric)


def scored(eval_set: EvalSet, results: list[dict], model, obj: ObjectModel | None, fov_deg: float,
           symmetry=None, resamples: int = 0) -> dict:
    """`drwlc.evaluation.metrics.score` of results, with the 6-DoF metrics where the set has exact R, t
    (results without their own R, t get the detection's: `drwlc.geometry.detection_pose.with_Rt`), and the
    errors modulo a declared `symmetry`; with `resamples` > 0 the 95% intervals of the headline numbers
    (``<metric>_ci_low`` / ``_ci_high``, `drwlc.evaluation.bootstrap`, the bootstrap over the images)."""
    from drwlc.evaluation.bootstrap import confidence_intervals
    from drwlc.evaluation.metrics import has_Rt
    from drwlc.geometry.detection_pose import with_Rt

    if obj is None or not has_Rt(eval_set.labels["annotations"]):
        return {**score(eval_set.labels, results, symmetry=symmetry),
                **confidence_intervals(eval_set.labels, results, None, resamples)}
    cams = dict(zip((int(im["id"]) for im in eval_set.labels["images"]), set_intrinsics(eval_set, fov_deg)))
    if not has_Rt(results):
        results = with_Rt(results, cams, model)
    return {**score(eval_set.labels, results, obj.points, obj.diameter, obj.symmetric, symmetry),
            **confidence_intervals(eval_set.labels, results, obj, resamples)}


def refine_subset(eval_set: EvalSet, count: int) -> EvalSet:
    """The set's first `count` images and their labels (0 or more than it has: the whole set), those refined."""
    n = count or len(eval_set.images)
    if n >= len(eval_set.images):
        return eval_set
    labels = eval_set.labels
    keep = {int(im["id"]) for im in labels["images"][:n]}
    labels = {**labels, "images": labels["images"][:n],
              "annotations": [a for a in labels["annotations"] if int(a["image_id"]) in keep]}
    return EvalSet(eval_set.name, eval_set.images[:n], labels)


def refine_items(subset: EvalSet, detections: list[dict], fov_deg: float) -> list[tuple]:
    """[(image, its detections best first, `Intrinsics`)] of the subset, as `drwlc.refine.parallel` takes
    them: the model's best detection of each image is refined, its next queries serve as extra starts."""
    ids = [int(im["id"]) for im in subset.labels["images"]]
    by_image: dict[int, list] = {}
    for r in detections:
        by_image.setdefault(int(r["image_id"]), []).append(r)
    return [(image, by_image.get(image_id, []), intr)
            for image, image_id, intr in zip(subset.images, ids, set_intrinsics(subset, fov_deg))]


def refined_from(items: list[tuple], refined: list[tuple[list[dict], float]]) -> tuple[list, dict]:
    """(the refined results, the refinement's stats: time a detection, share kept) of `refine_items`'
    items and `drwlc.refine.parallel.refine_images`' output for them."""
    results, seconds = [], []
    for (_, dets, _), (out, took) in zip(items, refined):
        results += out
        if dets:
            seconds.append(took)
    kept = [r.get("refined", False) for r in results]
    return results, {"refine_ms_per_detection": 1000.0 * float(np.mean(seconds)) if seconds else None,
                     "refined_share": float(np.mean(kept)) if kept else None, "n_refined_images": len(items)}


def crop_results(eval_set: EvalSet, refined: list[dict], fov_deg: float) -> list[dict]:
    """The refined results with the crop pose model's pose before refinement (``crop_R``,
    ``crop_t``) as their pose, viewpoint included; where PnP found none, the detection's
    (``refine_scores``' unrefined start) as refinement would have started from it."""
    from drwlc.geometry.pose6d import Rt_to_pose

    cams = dict(zip((int(im["id"]) for im in eval_set.labels["images"]), set_intrinsics(eval_set, fov_deg)))
    out = []
    for res in refined:
        if "crop_R" in res:
            r, t = np.reshape(res["crop_R"], (3, 3)), np.asarray(res["crop_t"], dtype=np.float64)
        else:
            start = res.get("refine_scores", {}).get("start")
            if start is None:
                out.append(res)
                continue
            r, t = np.reshape(start["R"], (3, 3)), np.asarray(start["t"], dtype=np.float64)
        pose = Rt_to_pose(r, t, cams[int(res["image_id"])])
        out.append({**res, "bbox": res.get("detector_bbox", res["bbox"]), "R": r.reshape(-1).tolist(),
                    "t": t.tolist(), "theta": float(pose["theta"]), "phi": float(pose["phi"]),
                    "gamma": float(pose["gamma"]), "roll": float(pose["roll"])})
    return out
