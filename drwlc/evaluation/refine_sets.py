"""Refinement of the evaluation sets: each set's first images, every image of every set on every core.

The refined model's best detection of each image of a set's first `refine.subset` images is
refined (`drwlc.refine.Refiner.refine_image_results`); the images of all sets are one pool of
forked workers (`drwlc.refine.parallel`; taken a set at a time, the second core idled through
each set's last refinements). With a crop pose model the refined results carry its pose before
refinement, and `crop_results` makes those the results' poses.
"""

from __future__ import annotations

import numpy as np
from tqdm.auto import tqdm

from drwlc.evaluation.sets import EvalSet, refine_subset, set_intrinsics


def refine_items(subset: EvalSet, detections: list[dict], fov_deg: float) -> list[tuple]:
    """[(image, its detections best first, `Intrinsics`)] of the subset, as `drwlc.refine.parallel` takes
    them (the model's best detection of each image is refined); `detections` may hold other images'."""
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


def refine_all(refiner, subsets: dict[str, EvalSet], detections: dict[str, list], fov_deg: float, workers: int,
               progress: bool = True) -> dict[str, tuple[list, dict]]:
    """{set: (refined results, stats)} of every subset's images from `detections` {set: results of
    the set's images}, refined in one pool."""
    from drwlc.refine.parallel import refine_images

    items = {name: refine_items(subset, detections[name], fov_deg) for name, subset in subsets.items()}
    flat = [item for name in items for item in items[name]]
    with tqdm(total=len(flat), desc="refine", unit="image", disable=not progress) as bar:
        done = refine_images(refiner, flat, workers, progress=bar.update)
    out, at = {}, 0
    for name, its in items.items():
        out[name] = refined_from(its, done[at:at + len(its)])
        at += len(its)
    return out


def refine_sets(renderer, refine_cfg, estimator, eval_sets: list[EvalSet], detections: dict, fov_deg: float,
                workers: int) -> tuple[dict, dict, dict]:
    """({set: refined results}, {set: crop pose results, none without `estimator`}, {set: stats}) of
    each set's first `refine_cfg.subset` images (a `drwlc.refine.RefineConfig`) from `detections`
    {set: the model's results}; `estimator` a `drwlc.croppose.pnp.CropPoseEstimator` or None."""
    from drwlc.refine import Refiner

    subsets = {es.name: refine_subset(es, refine_cfg.subset) for es in eval_sets}
    refined = refine_all(Refiner(renderer, refine_cfg, estimator), subsets, detections, fov_deg, workers)
    results = {name: out for name, (out, _) in refined.items()}
    stats = {name: s for name, (_, s) in refined.items()}
    crop = {name: crop_results(subsets[name], results[name], fov_deg) for name in results} if estimator else {}
    return results, crop, stats
