"""Refinement's time and accuracy on a detection, beside the unrefined inference's, in one run, one thread.

    python benchmarks/refine.py [--params params.yaml] [--model data/check/model.pt] [--nerf data/nerf]
                                [--test data/test] [--sets clean,scenes] [--count 50]
                                [--out reports/refine/benchmark.json] [-S refine.KEY=VALUE ...]
                                [--crop-pose data/crop_pose/model.pt]

    python benchmarks/refine.py --count 100 -S refine.iterations=[6,5,3] --out reports/refine/iter653.json

For each set, the first `--count` images: DETR-DR's prediction alone (batch 1, the `detect`
case), then refinement of its best detection with params.yaml's `refine` section (the
NerfTree's compiled Jacobians; the first call compiles and is left out of the times, not of
the errors). Each `-S refine.KEY=VALUE` (repeatable; VALUE read as YAML, as `dvc exp run -S`
reads it: ``-S refine.iterations=[6,5,3] -S refine.huber=0.5``) overrides one key of that
section for this run; a key the section does not have, or a value out of its range, is refused
in one line. `--crop-pose` gives the refiner the crop pose model's PnP start (`refine.crop_start`).

Accuracy is scored as the evaluate stage scores the `refined` model (`drwlc.evaluation.metrics.pose_errors`)
against the set's annotations.json: each ground-truth object's detection is the best-scoring one
with box IoU >= 0.5; over those, theta's error (wrap-aware) and phi's, in degrees, of the best
detection before refinement and after (refinement keeps the box, so both count the same objects).
With a declared symmetry (``capture.symmetry``) theta's error modulo it too. The boxes' COCO mAP
and AP50 before and after (the same detections: they move only with ``refine.refit_box``).

Prints one line a set: inference's median ms an image; refinement's median ms a detection
(mean, 90th percentile); theta's and phi's mean error before -> after (their medians); the
objects found of the set's. Writes the same to `--out` (ms rounded to 0.1, degrees to 0.01),
with the `refine` config the run used and the overrides. Target (issue 12): <= 250 ms a detection.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.experiments import parse_override  # noqa: E402
from drwlc.core.config import from_params, to_dict  # noqa: E402
from drwlc.core.errors import InputError  # noqa: E402
from drwlc.core.io import read_rgb, write_json  # noqa: E402
from drwlc.core.stage import load_config, run_stage  # noqa: E402
from drwlc.detr.inference import load_model, predict  # noqa: E402
from drwlc.evaluation.metrics import SYMMETRY_METRIC_NAMES, coco_ap, has_Rt, pose_errors, pose_metrics  # noqa: E402
from drwlc.evaluation.scoring import load_object_model  # noqa: E402
from drwlc.evaluation.sets import EvalSet, set_intrinsics  # noqa: E402
from drwlc.formats.coco import read_labels  # noqa: E402
from drwlc.geometry.symmetry import symmetry_period  # noqa: E402
from drwlc.nerf import load_renderer, read_meta  # noqa: E402
from drwlc.refine import RefineConfig, Refiner  # noqa: E402

SECTION = "refine"
ERROR_KEYS = ("theta_mean_deg", "theta_median_deg", "phi_mean_deg", "phi_median_deg")


def refine_overrides(items) -> dict:
    """``["refine.iterations=[6,5,3]", ...]`` -> {"iterations": [6, 5, 3], ...} (values read as
    YAML); InputError for an item that is not ``refine.KEY=VALUE``."""
    out = {}
    for text in items or ():
        try:
            key, value = parse_override(text)
        except ValueError:
            key, value = (), None
        if len(key) != 2 or key[0] != SECTION or not key[1]:
            raise InputError(f"-S {text}: an override reads {SECTION}.KEY=VALUE (a key of params.yaml's "
                             f"{SECTION} section)")
        out[key[1]] = value
    return out


def refine_config(params: str, overrides: dict) -> RefineConfig:
    """params.yaml's `refine` section with `overrides` on top, checked as `from_params` checks it
    (an unknown key or a bad value: InputError, one line, naming ``-S refine.KEY``)."""
    base = load_config(params, SECTION, RefineConfig)
    return from_params(RefineConfig, overrides, SECTION, file="-S", base=base) if overrides else base


def first_images(labels: dict, count: int) -> dict:
    """The labels of the first `count` images and of their annotations only."""
    images = labels["images"][:count]
    keep = {int(im["id"]) for im in images}
    return {**labels, "images": images, "annotations": [a for a in labels["annotations"] if int(a["image_id"]) in keep]}


def error_summary(labels: dict, results: list[dict], symmetry=None) -> dict:
    """Theta's and phi's mean and median errors (degrees) of `results` against `labels`, as the
    evaluate stage computes them (`drwlc.evaluation.metrics.pose_errors`: matched at IoU >= 0.5, theta
    wrap-aware; modulo a declared `symmetry` too), and the objects found (n_found of n_gt).
    An error is None when no object is found."""
    errors = pose_errors(labels, results, symmetry)
    keys = ERROR_KEYS + (SYMMETRY_METRIC_NAMES if symmetry_period(symmetry) is not None else ())
    return {**{k: errors[k] for k in keys}, "n_found": errors["n_found"], "n_gt": errors["n_gt"]}


def add_summary(labels: dict, results: list[dict], obj, cams: dict, model) -> dict:
    """ADD-0.1d recall and the rotation error's median (degrees) of `results` (results without
    R, t get the detection's, as evaluate gives them: `drwlc.geometry.detection_pose.with_Rt`), as evaluate scores
    them; {} when the set has no object model or no exact R, t."""
    from drwlc.geometry.detection_pose import with_Rt

    if obj is None or not labels["annotations"] or not has_Rt(labels["annotations"]):
        return {}
    if not has_Rt(results):
        results = with_Rt(results, cams, model)
    m = pose_metrics(labels, results, obj.points, obj.diameter, obj.symmetric)
    return {"add_recall": m["add_recall"], "rot_err_median_deg": m["rot_err_median_deg"]}


def per_image(labels: dict, unrefined: list[dict], refined: list[dict]) -> list[dict]:
    """A row a ground-truth object: its image, theta's error (degrees, wrap-aware) before and
    after refinement (None where not found), whether the refined pose was kept, and the scores
    at the start and the end: what a keep rule can be tried on offline."""
    from drwlc.evaluation.metrics import match_poses
    from drwlc.geometry.viewpoint import angle_error

    rows = []
    for (ann, before), (_, after) in zip(match_poses(labels, unrefined), match_poses(labels, refined)):
        err = lambda p: None if p is None else round(float(angle_error(p["theta"], ann["theta"])), 3)  # noqa: E731
        rows.append({"image_id": int(ann["image_id"]), "theta_before": err(before), "theta_after": err(after),
                     "refined": None if after is None else bool(after.get("refined", False)),
                     "start_score": None if after is None else after.get("refine_start_score"),
                     "end_score": None if after is None else after.get("refine_score"),
                     "start": None if after is None else after.get("refine_start"),
                     "scores": None if after is None else after.get("refine_scores")})
    return rows


def _ms(seconds: list[float], how) -> float | None:
    return round(1000.0 * float(how(seconds)), 1) if seconds else None


def _deg(summary: dict) -> dict:
    """`error_summary`'s degrees rounded to 0.01, the APs to 0.001 (the counts as they are)."""
    return {k: round(v, 3 if k in ("map", "ap50", "ap75") else 2) if isinstance(v, float) else v
            for k, v in summary.items()}


def _f(value, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def set_line(name: str, row: dict) -> str:
    """The line printed for a set (see the module docstring)."""
    before, after = row["unrefined"], row["refined"]

    def change(key: str) -> str:
        return f"{_f(before[f'{key}_mean_deg'], 2)} -> {_f(after[f'{key}_mean_deg'], 2)} deg " \
               f"(median {_f(before[f'{key}_median_deg'], 2)} -> {_f(after[f'{key}_median_deg'], 2)})"

    sym = f", theta sym {change('theta_sym')}" if "theta_sym_mean_deg" in before else ""
    if before.get("add_recall") is not None:
        sym += f", ADD-0.1d {_f(before['add_recall'], 3)} -> {_f(after['add_recall'], 3)}"
    if before.get("map") is not None:
        sym += (f", mAP {_f(before['map'], 3)} -> {_f(after['map'], 3)} "
                f"(AP50 {_f(before['ap50'], 3)} -> {_f(after['ap50'], 3)})")
    return (f"{name}: inference {_f(row['inference_ms_median'], 1)} ms an image, refinement "
            f"{_f(row['refine_ms_median'], 0)} ms a detection (median; mean {_f(row['refine_ms_mean'], 0)}, "
            f"90th percentile {_f(row['refine_ms_p90'], 0)}); theta {change('theta')}, phi {change('phi')}{sym}; "
            f"{before['n_found']} of {before['n_gt']} objects found, {row['refined_share']:.0%} refined")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--model", default="data/check/model.pt")
    ap.add_argument("--nerf", default="data/nerf")
    ap.add_argument("--test", default="data/test")
    ap.add_argument("--sets", default="clean,scenes")
    ap.add_argument("--count", type=int, default=50)
    ap.add_argument("--out", default="reports/refine/benchmark.json")
    ap.add_argument("--crop-pose", default=None, help="the crop_pose stage's model: refinement's PnP start")
    ap.add_argument("-S", dest="overrides", action="append", default=[], metavar="refine.KEY=VALUE",
                    help="override a key of params.yaml's refine section (repeatable; VALUE read as YAML)")
    args = ap.parse_args(argv)
    overrides = refine_overrides(args.overrides)
    cfg = refine_config(args.params, overrides)
    from drwlc.capture.config import CaptureConfig

    symmetry = load_config(args.params, "capture", CaptureConfig).symmetry
    torch.set_num_threads(1)
    model = load_model(args.model)
    crop_pose = None
    if args.crop_pose is not None:
        from drwlc.croppose.pnp import CropPoseEstimator

        crop_pose = CropPoseEstimator.load(args.crop_pose)
    refiner = Refiner(load_renderer(args.nerf), cfg, crop_pose)
    fov = float(read_meta(args.nerf)["fov_deg"])
    obj = load_object_model(Path(args.test))
    out = {"threads": 1, "count": args.count, "target_ms": 250.0, "overrides": overrides, "refine": to_dict(cfg),
           "crop_pose": args.crop_pose}
    for name in args.sets.split(","):
        folder = Path(args.test) / name
        labels = first_images(read_labels(folder / "annotations.json"), args.count)
        images = [read_rgb(folder / im["file_name"]) for im in labels["images"]]
        cams = set_intrinsics(EvalSet(name, images, labels), fov)
        ids = {int(im["id"]): intr for im, intr in zip(labels["images"], cams)}
        infer, refine, unrefined, refined = [], [], [], []
        for k, (image, im, intr) in enumerate(zip(images, labels["images"], cams)):
            start = time.perf_counter()
            dets = predict(model, [image], top_k=1, image_ids=[int(im["id"])])
            infer.append(time.perf_counter() - start)
            if not dets:
                continue
            start = time.perf_counter()
            refined += refiner.refine_image_results(image, dets, intr)
            if k:  # the first call compiles the kernels
                refine.append(time.perf_counter() - start)
            unrefined.append(dets[0])  # the best detection, the one refined
        row = {"inference_ms_median": _ms(infer, statistics.median), "refine_ms_median": _ms(refine, statistics.median),
               "refine_ms_mean": _ms(refine, np.mean), "refine_ms_p90": _ms(refine, lambda s: np.percentile(s, 90)),
               "refined_share": float(np.mean([r.get("refined", False) for r in refined])) if refined else 0.0,
               "unrefined": _deg({**error_summary(labels, unrefined, symmetry), **coco_ap(labels, unrefined),
                                  **add_summary(labels, unrefined, obj, ids, model)}),
               "refined": _deg({**error_summary(labels, refined, symmetry), **coco_ap(labels, refined),
                                **add_summary(labels, refined, obj, ids, model)})}
        out[name] = row
        out.setdefault("images", {})[name] = per_image(labels, unrefined, refined)
        print(set_line(name, row), flush=True)
    write_json(args.out, out)
    return 0


if __name__ == "__main__":
    run_stage(main)
