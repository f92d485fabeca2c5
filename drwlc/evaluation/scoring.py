"""Scoring a model on a set: its results, COCO metrics, pose and 6-DoF errors.

Metrics are named as `drwlc.evaluation.metrics.score` names them, plus ``images_per_s``; with a
declared symmetry of the object (``capture.symmetry``) also the theta and rotation errors modulo
it (``theta_sym_*``, ``rot_sym_err_*``) beside the plain ones, and ADD-S for ADD.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drwlc.detr.multiscale import MultiScaleConfig
from drwlc.evaluation.detect import detect_set
from drwlc.evaluation.metrics import accumulated_cocoeval, match_poses, score, topk_recall
from drwlc.evaluation.sets import EvalSet, set_intrinsics
from drwlc.geometry.symmetry import symmetric_theta_error, symmetry_period
from drwlc.geometry.viewpoint import angle_error


def model_metrics(eval_set: EvalSet, results: list[dict], seconds: float, model, obj: "ObjectModel | None" = None,
                  fov_deg: float = 40.0, symmetry=None, resamples: int = 0) -> dict:
    """The metrics of a model's `results` on a set that took it `seconds` (`detect_set`): `scored`'s
    (6-DoF ones too with the object's model `obj`; errors modulo a declared `symmetry` too;
    `resamples` > 0: the bootstrap's intervals), the top-1 recall and the throughput
    (``images_per_s``, ``ms_per_image``)."""
    metrics = {**scored(eval_set, results, model, obj, fov_deg, symmetry, resamples),
               **topk_recall(eval_set.labels, results, symmetry, ks=(1,))}
    metrics["images_per_s"] = len(eval_set.images) / seconds if seconds > 0 else None
    metrics["ms_per_image"] = 1000.0 * seconds / len(eval_set.images) if eval_set.images else None
    return metrics


def evaluate_model(model, eval_set: EvalSet, score_threshold: float, top_k: int, obj: "ObjectModel | None" = None,
                   fov_deg: float = 40.0, symmetry=None, detection: MultiScaleConfig = MultiScaleConfig(),
                   resamples: int = 0) -> tuple[dict, list[dict]]:
    """(metrics, results) of one model on one set: `detect_set`, then `model_metrics`."""
    results, seconds = detect_set(model, eval_set, score_threshold, top_k, detection)
    return model_metrics(eval_set, results, seconds, model, obj, fov_deg, symmetry, resamples), results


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
