"""How far refinement moves from the true pose: the bias of its cost, apart from its starts.

    python benchmarks/refine_drift.py [--params params.yaml] [--nerf data/nerf] [--test data/test]
                                      [--sets clean,rooms_heldout] [--count 30] [--perturb 5]
                                      [-S refine.KEY=VALUE ...]

For the first `--count` objects of each set, refinement's levels (`Refiner.level`, coarse to fine,
params.yaml's `refine` section with the overrides) run from the annotation's exact (R, t), and
again from it turned by `--perturb` degrees about a random axis (seeded): no detector, no
template match, no choice among starts. On a perfect cost both stay at the truth; the rotation
error they end at is what the cost itself gets wrong on that set (a light, a shadow, clutter
at the contour, the roll prior against a rolled camera). Prints a line a set: the rotation
error's median and mean from the truth and from the perturbed start, and the share of perturbed
starts that end within 2 degrees.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.refine import refine_config, refine_overrides  # noqa: E402
from drwlc.cli_support import run_stage  # noqa: E402
from drwlc.coco import read_labels  # noqa: E402
from drwlc.io import read_rgb  # noqa: E402
from drwlc.nerf import load_renderer, read_meta  # noqa: E402
from drwlc.poses import Intrinsics, rotation_error_deg  # noqa: E402
from drwlc.refine import Refiner  # noqa: E402
from drwlc.refine.crop import crop_bounds, crop_level, step  # noqa: E402


def refine_from(refiner: Refiner, image: np.ndarray, r, t, box, intr: Intrinsics):
    """(R, t) after every level of refinement from (r, t), on the crop about `box`; None if the box leaves no crop."""
    cfg = refiner.cfg
    bounds = crop_bounds(box, cfg.margin, intr.width, intr.height)
    if bounds is None:
        return None
    crops = [crop_level(image, bounds, n, box) for n in cfg.rays]
    r, t, ev = refiner.level(r, t, crops[0], intr, cfg.blur[0], cfg.iterations[0])
    r, t, _ = refiner.finer_levels(r, t, ev, crops[1:], intr)  # the roll prior held as the refiner holds it
    return r, t


def set_drift(refiner: Refiner, folder: Path, fov: float, count: int, perturb: float, seed: int = 0) -> np.ndarray:
    """(n, 2) rotation errors (degrees) after refinement from the truth and from the perturbed truth."""
    labels = read_labels(folder / "annotations.json")
    images = {int(im["id"]): im for im in labels["images"]}
    rng = np.random.default_rng(seed)
    out = []
    for ann in labels["annotations"][:count]:
        im = images[int(ann["image_id"])]
        image = read_rgb(folder / im["file_name"]).astype(np.float64) / 255.0
        intr = Intrinsics.from_fov((image.shape[1], image.shape[0]), fov)
        r0, t0 = np.reshape(np.asarray(ann["R"], np.float64), (3, 3)), np.asarray(ann["t"], np.float64)
        axis = rng.normal(size=3)
        xi = np.concatenate([np.radians(perturb) * axis / np.linalg.norm(axis), np.zeros(3)])
        ends = [refine_from(refiner, image, r, t, ann["bbox"], intr) for r, t in [(r0, t0), step(r0, t0, xi)]]
        if all(e is not None for e in ends):
            out.append([float(rotation_error_deg(e[0], r0)) for e in ends])
    return np.asarray(out, np.float64).reshape(-1, 2)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--nerf", default="data/nerf")
    ap.add_argument("--test", default="data/test")
    ap.add_argument("--sets", default="clean,rooms_heldout")
    ap.add_argument("--count", type=int, default=30)
    ap.add_argument("--perturb", type=float, default=5.0, help="the second start's rotation from the truth (degrees)")
    ap.add_argument("-S", dest="overrides", action="append", default=[], metavar="refine.KEY=VALUE")
    args = ap.parse_args(argv)
    overrides = refine_overrides(args.overrides)
    cfg = replace(refine_config(args.params, overrides), template_starts=0)  # no templates: levels only
    torch.set_num_threads(1)
    refiner = Refiner(load_renderer(args.nerf), cfg)
    fov = float(read_meta(args.nerf)["fov_deg"])
    for name in args.sets.split(","):
        e = set_drift(refiner, Path(args.test) / name, fov, args.count, args.perturb)
        print(f"{name}: from the truth median {np.median(e[:, 0]):.2f} mean {e[:, 0].mean():.2f} deg; from "
              f"{args.perturb:g} deg off median {np.median(e[:, 1]):.2f} mean {e[:, 1].mean():.2f}, within 2 deg "
              f"{(e[:, 1] < 2.0).mean():.2f} ({len(e)} objects{', ' + str(overrides) if overrides else ''})", flush=True)
    return 0


if __name__ == "__main__":
    run_stage(main)
