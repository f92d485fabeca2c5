"""The `drwlc` command line (also `python -m drwlc`).

    drwlc detect IMAGES_OR_FOLDER... --model data/check/model.pt --out predictions.json
                 [--overlay DIR] [--fov-deg F] [--score-threshold S] [--top-k K]
    drwlc summary [--metrics reports/evaluate/metrics.json]

writes COCO results (one entry a detection: image_id, file_name, category_id, bbox in the
original image's pixels, score, theta, phi, gamma). Images of any size are resized as the
model needs. An unreadable file is reported on stderr, naming it, and skipped; the rest
of the folder is still processed and the exit status is 1.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from drwlc.detr.inference import DEFAULT_TOP_K
from drwlc.errors import InputError
from drwlc.io import list_images

def collect_images(inputs: list[str]) -> list[Path]:
    """Files given directly plus the image files of the given folders, sorted, in order."""
    files: list[Path] = []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            files += list_images(p)
        elif p.exists():
            files.append(p)
        else:
            raise InputError(f"{p}: no such file or folder")
    return files


def gamma_scale(model, fov_deg: float | None, width: int, height: int) -> float:
    """Factor from the model's gamma (its training camera) to the user's camera.

    The model reads distance from apparent size as if the image's longer side had the
    training field of view; a camera of horizontal field of view `fov_deg` has focal
    f = W / (2 tan(fov / 2)), so the distance is scaled by f / f_model.
    """
    train_fov = getattr(model, "fov_deg", None)
    if fov_deg is None or train_fov is None:
        return 1.0
    focal = 0.5 * width / math.tan(math.radians(fov_deg) / 2)
    focal_model = 0.5 * max(width, height) / math.tan(math.radians(train_fov) / 2)
    return focal / focal_model


def detect(args) -> int:
    from tqdm import tqdm

    from drwlc.detr.inference import load_model, predict
    from drwlc.io import read_rgb, write_json
    from drwlc.overlay import pose_inset

    if args.fov_deg is not None and not 1.0 <= args.fov_deg <= 170.0:
        raise InputError(f"--fov-deg={args.fov_deg} must be in [1, 170] degrees")
    if not Path(args.model).is_file():
        raise InputError(f"{args.model}: model checkpoint not found")
    model = load_model(args.model)
    files = collect_images(args.inputs)
    renderer = None
    if args.overlay and args.nerf:
        from drwlc.nerf import load_renderer

        renderer = load_renderer(args.nerf)
    results, failed = [], 0
    for image_id, path in enumerate(tqdm(files, desc="detect", unit="image", disable=len(files) < 2), start=1):
        try:
            rgb = read_rgb(path)
        except InputError as e:
            print(f"error: {e}", file=sys.stderr)
            failed += 1
            continue
        dets = predict(model, [rgb], score_threshold=args.score_threshold, top_k=args.top_k,
                       image_ids=[image_id])
        inset = pose_inset(renderer, dets[0], getattr(model, "fov_deg", None) or 40.0) if renderer is not None and dets else None
        scale = gamma_scale(model, args.fov_deg, rgb.shape[1], rgb.shape[0])
        for d in dets:
            d["gamma"] *= scale
            d["file_name"] = str(path)
        results += dets
        if args.overlay:
            from drwlc.overlay import draw_detections
            from drwlc.io import write_png

            write_png(Path(args.overlay) / f"{path.stem}.png", draw_detections(rgb, dets, inset=inset))
    write_json(args.out, results)
    print(f"{len(results)} detections in {len(files) - failed} images -> {args.out}"
          + (f"; {failed} unreadable" if failed else ""), file=sys.stderr)
    return 1 if failed else 0


def summary(args) -> int:
    """Print the headline numbers of an evaluate run and where the rest lives."""
    from drwlc.evaluate import summary_table
    from drwlc.io import read_json

    path = Path(args.metrics)
    print(summary_table(read_json(path, "metrics file", "run `dvc repro` first")))
    print(f"\nErrors in degrees. Every metric: `dvc metrics show --md`, {path}; tables with the paper's "
          "numbers: reports/tables.md; figures: reports/evaluate/.")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="drwlc", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    d = sub.add_parser("detect", help="detect the object and its viewpoint in images")
    d.add_argument("inputs", nargs="+", help="image files and/or folders of images")
    d.add_argument("--model", default="data/check/model.pt", help="a DETR-DR checkpoint")
    d.add_argument("--out", default="predictions.json", help="COCO results JSON to write")
    d.add_argument("--overlay", default=None, help="folder for images with boxes and poses drawn")
    d.add_argument("--nerf", default=None,
                   help="a nerf_fit output (data/nerf): overlays get the render at the predicted pose as an inset")
    d.add_argument("--fov-deg", type=float, default=None,
                   help="horizontal field of view of the images' camera; gamma is reported for it")
    d.add_argument("--score-threshold", type=float, default=0.5)
    d.add_argument("--top-k", type=int, default=DEFAULT_TOP_K, help="detections kept per image at most")
    d.set_defaults(func=detect)
    s = sub.add_parser("summary", help="print the headline numbers of the last evaluate run")
    s.add_argument("--metrics", default="reports/evaluate/metrics.json")
    s.set_defaults(func=summary)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
