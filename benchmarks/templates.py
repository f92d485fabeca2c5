"""How well the template match alone finds the viewpoint: top-K on the ground-truth boxes or the detector's.

    python benchmarks/templates.py [--nerf data/nerf] [--test data/test] [--sets clean,scenes,photos]
                                   [--count 100] [--step 10 10] [--size 32] [--separation 20]
                                   [--model data/check/model.pt] [--box-scales 0.87 1 1.15] [--box-shift 0.1]

Renders the `drwlc.refine.templates.TemplateBank` of the NerfTree (as evaluate's refiner does
with `refine.template_*`), then for the first `--count` objects of each set matches the crop about
the true box and prints one line a set: the best template's median error and the share of objects
with one of the first 1, 3, 5 templates within 15 degrees (the angle between viewing directions,
roll left out: the templates have none), and the match's milliseconds a detection. One thread.

With `--model`, the crop is about that model's best box on the image instead (as evaluate's
refiner sees it), and the recall is also split by that box's IoU with the true one (a box on
another object, a loose box, a tight one), which tells a wrong detection from a poor match.
`--box-scales` and `--box-shift` match about boxes scaled and shifted from it as well, as
`refine.template_box_scales` and `refine.template_box_shift` do (`drwlc.refine.templates.jittered_boxes`).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def direction_error(a: dict, b: dict) -> float:
    from drwlc.poses import camera_position

    cos = camera_position(a["theta"], a["phi"], 1.0) @ camera_position(b["theta"], b["phi"], 1.0)
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--nerf", default="data/nerf")
    ap.add_argument("--test", default="data/test")
    ap.add_argument("--sets", default="clean,scenes,photos")
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--step", type=float, nargs=2, default=[10.0, 10.0])
    ap.add_argument("--size", type=int, default=32)
    ap.add_argument("--separation", type=float, default=20.0)
    ap.add_argument("--model", default=None, help="match about this checkpoint's best box, not the true box")
    ap.add_argument("--box-scales", type=float, nargs="+", default=[1.0], help="also about the box scaled by these")
    ap.add_argument("--box-shift", type=float, default=0.0, help="... and shifted by this share of its larger side")
    args = ap.parse_args(argv)

    import torch

    from drwlc.boxes import box_iou
    from drwlc.coco import read_labels
    from drwlc.detr.inference import load_model, predict
    from drwlc.io import read_rgb
    from drwlc.nerf.artifact import load_renderer
    from drwlc.refine.templates import TemplateBank

    torch.set_num_threads(1)
    started = time.perf_counter()
    bank = TemplateBank.render(load_renderer(args.nerf), *args.step, args.size)
    print(f"templates: {len(bank.viewpoints)} in {time.perf_counter() - started:.1f} s")
    model = load_model(args.model) if args.model else None
    for name in args.sets.split(","):
        folder = Path(args.test) / name
        labels = read_labels(folder / "annotations.json")
        files = {int(im["id"]): im["file_name"] for im in labels["images"]}
        errors, seconds, ious = [], [], []
        for ann in labels["annotations"][:args.count]:
            rgb = read_rgb(folder / files[int(ann["image_id"])])
            box = ann["bbox"]
            if model is not None:
                found = predict(model, [rgb], score_threshold=0.0, top_k=1)
                box = found[0]["bbox"] if found else box
                ious.append(float(box_iou(box, ann["bbox"])))
            image = rgb.astype(np.float32) / 255.0
            started = time.perf_counter()
            views = bank.hypotheses(image, box, 5, args.separation, scales=args.box_scales, shift=args.box_shift)
            seconds.append(time.perf_counter() - started)
            e = [direction_error(v, ann) for v in views]
            errors.append(e + [e[-1]] * (5 - len(e)))
        e = np.minimum.accumulate(np.asarray(errors), axis=1)
        print(f"{name}: best template's error median {np.median(e[:, 0]):.1f} deg; within 15 deg: top-1 "
              f"{(e[:, 0] < 15).mean():.2f}, top-3 {(e[:, 2] < 15).mean():.2f}, top-5 {(e[:, 4] < 15).mean():.2f}; "
              f"{1000 * np.median(seconds):.1f} ms a detection ({len(e)} objects)")
        if ious:
            iou = np.asarray(ious)
            for lo, hi in ((0.0, 0.5), (0.5, 0.7), (0.7, 0.85), (0.85, 1.01)):
                sel = (iou >= lo) & (iou < hi)
                if sel.any():
                    print(f"  box IoU [{lo:.2f}, {min(hi, 1.0):.2f}): {sel.sum()} objects, top-1 "
                          f"{(e[sel, 0] < 15).mean():.2f}, top-5 {(e[sel, 4] < 15).mean():.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
