"""The crop pose alone (no refinement) on whole test sets, for one or more crop pose models, one thread.

    python benchmarks/crop_pose.py [--models data/crop_pose/model.pt[,other.pt ...]] [--detector data/check/model.pt]
                                   [--test data/test] [--sets clean,scenes,photos_rolled] [--count 0]
                                   [--out reports/crop_pose/benchmark.json]

For each set (the rolled ones derived as evaluate derives them, `evaluate.roll_deg`, `evaluate.paper_seed`):
the detector's best detection of each image, found as evaluate finds it (`evaluate.detection`), then each
crop pose model's PnP pose of it (`drwlc.croppose.pnp.CropPoseEstimator.pose`; where PnP finds none,
the detection's own pose). Scored as evaluate scores its `crop` row: the rotation error median and
ADD-0.1d, the crop pose's median ms. Prints a line a model and set; writes them to `--out`.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from drwlc.core.io import write_json  # noqa: E402
from drwlc.core.stage import load_config, run_stage  # noqa: E402
from drwlc.croppose.pnp import CropPoseEstimator  # noqa: E402
from drwlc.detr.inference import load_model  # noqa: E402
from drwlc.detr.multiscale import detect_images  # noqa: E402
from drwlc.evaluation.config import ROLLED_SETS, EvaluateConfig  # noqa: E402
from drwlc.evaluation.scoring import load_object_model, scored  # noqa: E402
from drwlc.evaluation.sets import EvalSet, load_coco_set, rolled_coco_set, set_intrinsics  # noqa: E402
from drwlc.geometry.detection_pose import add_Rt  # noqa: E402
from drwlc.geometry.pose6d import Rt_to_pose  # noqa: E402
from drwlc.nerf import read_meta  # noqa: E402


def load_set(name: str, test: Path, cfg: EvaluateConfig, count: int) -> EvalSet:
    es = (rolled_coco_set(name, test / ROLLED_SETS[name], cfg.roll_deg, cfg.paper_seed) if name in ROLLED_SETS
          else load_coco_set(name, test / name))
    if not count or count >= len(es.images):
        return es
    keep = {int(im["id"]) for im in es.labels["images"][:count]}
    labels = {**es.labels, "images": es.labels["images"][:count],
              "annotations": [a for a in es.labels["annotations"] if int(a["image_id"]) in keep]}
    return EvalSet(name, es.images[:count], labels)


def crop_poses(estimator, es: EvalSet, detections: list[dict], cams: dict) -> tuple[list[dict], list[float]]:
    """The detections with the crop pose as their pose (theta, phi, gamma, R, t), and the times."""
    images = dict(zip((int(im["id"]) for im in es.labels["images"]), es.images))
    out, seconds = [], []
    for det in detections:
        intr = cams[int(det["image_id"])]
        start = time.perf_counter()
        found = estimator.pose(images[int(det["image_id"])], det["bbox"], intr)
        seconds.append(time.perf_counter() - start)
        if found is None:
            out.append(add_Rt(dict(det), intr))
            continue
        pose = Rt_to_pose(found.r, found.t, intr)
        out.append({**det, "R": found.r.reshape(-1).tolist(), "t": found.t.tolist(), "theta": float(pose["theta"]),
                    "phi": float(pose["phi"]), "gamma": float(pose["gamma"])})
    return out, seconds


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--models", default="data/crop_pose/model.pt", help="crop pose models, comma-separated")
    ap.add_argument("--detector", default="data/check/model.pt")
    ap.add_argument("--nerf", default="data/nerf", help="for the rig camera's field of view")
    ap.add_argument("--test", default="data/test")
    ap.add_argument("--sets", default="clean,scenes,shadows,photos,rooms_heldout,photos_rolled,rooms_heldout_rolled")
    ap.add_argument("--count", type=int, default=0, help="the first this many images a set (0: all)")
    ap.add_argument("--out", default="reports/crop_pose/benchmark.json")
    args = ap.parse_args(argv)
    cfg = load_config(args.params, "evaluate", EvaluateConfig)
    torch.set_num_threads(1)
    detector = load_model(args.detector)
    estimators = {path: CropPoseEstimator.load(path) for path in args.models.split(",")}
    fov = float(read_meta(args.nerf)["fov_deg"])
    obj = load_object_model(Path(args.test))
    out: dict = {"threads": 1, "count": args.count, "models": {}}
    for name in args.sets.split(","):
        es = load_set(name, Path(args.test), cfg, args.count)
        ids = [int(im["id"]) for im in es.labels["images"]]
        cams = dict(zip(ids, set_intrinsics(es, fov)))
        detections = detect_images(detector, es.images, cfg.detection, cfg.score_threshold, 1, ids)
        for path, estimator in estimators.items():
            results, seconds = crop_poses(estimator, es, detections, cams)
            m = scored(es, results, detector, obj, fov)
            row = {"rot_err_median_deg": m.get("rot_err_median_deg"), "add_recall": m.get("add_recall"),
                   "ms_median": 1000.0 * statistics.median(seconds) if seconds else None, "images": len(es.images)}
            out["models"].setdefault(path, {})[name] = row
            print(f"{path} {name}: rotation median {row['rot_err_median_deg']:.2f} deg, ADD-0.1d "
                  f"{row['add_recall']:.3f}, {row['ms_median']:.1f} ms a crop pose", flush=True)
    write_json(args.out, out)
    return 0


if __name__ == "__main__":
    run_stage(main)
