"""Refinement's time a detection beside the unrefined inference's, in one run, one thread.

    python benchmarks/refine.py [--model data/check/model.pt] [--nerf data/nerf] [--test data/test]
                                [--sets clean,scenes] [--count 50] [--out reports/refine/benchmark.json]

For each set, the first `--count` images: DETR-DR's prediction alone (batch 1, the `detect`
case), then refinement of its best detection with the params.yaml `refine` section (the
NerfTree's compiled Jacobians; the first call compiles and is left out). Prints one line a set
and writes the medians and means (ms) to `--out`. Target (issue 12): <= 250 ms a detection.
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

from drwlc.cli_support import load_config  # noqa: E402
from drwlc.coco import read_labels  # noqa: E402
from drwlc.detr.inference import load_model, predict  # noqa: E402
from drwlc.evaluate import EvalSet, set_intrinsics  # noqa: E402
from drwlc.io import read_rgb, write_json  # noqa: E402
from drwlc.nerf import load_renderer, read_meta  # noqa: E402
from drwlc.refine import RefineConfig, Refiner  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--model", default="data/check/model.pt")
    ap.add_argument("--nerf", default="data/nerf")
    ap.add_argument("--test", default="data/test")
    ap.add_argument("--sets", default="clean,scenes")
    ap.add_argument("--count", type=int, default=50)
    ap.add_argument("--out", default="reports/refine/benchmark.json")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    cfg = load_config(args.params, "refine", RefineConfig)
    model = load_model(args.model)
    refiner = Refiner(load_renderer(args.nerf), cfg)
    fov = float(read_meta(args.nerf)["fov_deg"])
    out = {"threads": 1, "count": args.count, "target_ms": 250.0}
    for name in args.sets.split(","):
        folder = Path(args.test) / name
        labels = read_labels(folder / "annotations.json")
        labels = {**labels, "images": labels["images"][:args.count]}
        images = [read_rgb(folder / im["file_name"]) for im in labels["images"]]
        cams = set_intrinsics(EvalSet(name, images, labels), fov)
        infer, refine = [], []
        for k, (image, intr) in enumerate(zip(images, cams)):
            start = time.perf_counter()
            dets = predict(model, [image], top_k=1 + cfg.query_starts, image_ids=[k])
            infer.append(time.perf_counter() - start)
            if not dets:
                continue
            start = time.perf_counter()
            refiner.refine_image_results(image, dets, intr)
            if k:  # the first call compiles the kernels
                refine.append(time.perf_counter() - start)
        row = {"inference_ms_median": 1000 * statistics.median(infer), "refine_ms_median": 1000 * statistics.median(refine),
               "refine_ms_mean": 1000 * float(np.mean(refine)), "refine_ms_p90": 1000 * float(np.percentile(refine, 90))}
        out[name] = {k: round(v, 1) for k, v in row.items()}
        print(f"{name}: inference {row['inference_ms_median']:.1f} ms an image, refinement {row['refine_ms_median']:.0f} ms "
              f"a detection (median; mean {row['refine_ms_mean']:.0f}, 90th percentile {row['refine_ms_p90']:.0f})")
    write_json(args.out, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
