"""How well the template match alone finds the viewpoint: top-K on the ground-truth boxes.

    python benchmarks/templates.py [--nerf data/nerf] [--test data/test] [--sets clean,scenes,photos]
                                   [--count 100] [--step 10 10] [--size 32] [--separation 20]

Renders the `drwlc.refine.templates.TemplateBank` of the NerfTree (as evaluate's refiner does
with `refine.template_*`), then for the first `--count` objects of each set matches the crop about
the true box and prints one line a set: the best template's median error and the share of objects
with one of the first 1, 3, 5 templates within 15 degrees (the angle between viewing directions,
roll left out: the templates have none), and the match's milliseconds a detection. One thread.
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
    args = ap.parse_args(argv)

    import torch

    from drwlc.coco import read_labels
    from drwlc.io import read_rgb
    from drwlc.nerf.artifact import load_renderer
    from drwlc.refine.templates import TemplateBank

    torch.set_num_threads(1)
    started = time.perf_counter()
    bank = TemplateBank.render(load_renderer(args.nerf), *args.step, args.size)
    print(f"templates: {len(bank.viewpoints)} in {time.perf_counter() - started:.1f} s")
    for name in args.sets.split(","):
        folder = Path(args.test) / name
        labels = read_labels(folder / "annotations.json")
        files = {int(im["id"]): im["file_name"] for im in labels["images"]}
        errors, seconds = [], []
        for ann in labels["annotations"][:args.count]:
            image = read_rgb(folder / files[int(ann["image_id"])]).astype(np.float32) / 255.0
            started = time.perf_counter()
            views = bank.hypotheses(image, ann["bbox"], 5, args.separation)
            seconds.append(time.perf_counter() - started)
            e = [direction_error(v, ann) for v in views]
            errors.append(e + [e[-1]] * (5 - len(e)))
        e = np.minimum.accumulate(np.asarray(errors), axis=1)
        print(f"{name}: best template's error median {np.median(e[:, 0]):.1f} deg; within 15 deg: top-1 "
              f"{(e[:, 0] < 15).mean():.2f}, top-3 {(e[:, 2] < 15).mean():.2f}, top-5 {(e[:, 4] < 15).mean():.2f}; "
              f"{1000 * np.median(seconds):.1f} ms a detection ({len(e)} objects)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
