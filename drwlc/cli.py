"""The `drwlc` command line (also `python -m drwlc`).

    drwlc detect IMAGES_OR_FOLDER... [--model data/check/model.pt | --onnx model.onnx]
                 [--out predictions.json] [--overlay DIR] [--camera camera.json | --fov-deg F]
                 [--bop results.csv --obj-id N] [--refine --nerf data/nerf] [--score-threshold S] [--top-k K]
    drwlc export --onnx model.onnx [--model data/check/model.pt]
    drwlc summary [--metrics reports/evaluate/metrics.json] [--markdown] [--params params.yaml]

detect writes COCO results (one entry a detection: image_id, file_name, category_id, bbox in
the original image's pixels, score, theta, phi, gamma, and the object-to-camera pose R (9
numbers, row by row) and t (3, scene units) in the OpenCV camera of the images: `--camera`,
`--fov-deg`, or else the model's training camera, and ``hypotheses``, the top-K viewpoints
[{theta, phi, gamma, p}, ...] of the model's pose head, best first); `--bop` also writes them as a BOP results
CSV. With `--refine`, each image's best detection is refined by render-and-compare through
the NerfTree of `--nerf` (`drwlc.refine`): its pose, R and t become the refined ones, with a
score, and `refined` says whether the refined pose was kept. Images of any size are resized
as the model needs. An unreadable file is reported on
stderr, naming it, and skipped; the rest of the folder is still processed and the exit status
is 1. Bad options or a camera that does not fit an image: one line, exit 2, nothing written.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import sys
import tempfile
import time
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


DEFAULT_MODEL = "data/check/model.pt"


def gamma_scale(model, fov_deg: float | None, width: int, height: int) -> float:
    """Factor from the model's gamma (its training camera) to the user's camera.

    The model reads distance from apparent size as if the image's longer side had the
    training field of view; a camera of horizontal field of view `fov_deg` has focal
    f = W / (2 tan(fov / 2)), so the distance is scaled by f / f_model
    (`drwlc.camera.gamma_scale`, which takes any intrinsics).
    """
    from drwlc import camera
    from drwlc.poses import Intrinsics

    if fov_deg is None:
        return 1.0
    return camera.gamma_scale(model, Intrinsics.from_fov((width, height), fov_deg))


def _check_detect_options(args) -> None:
    """Every option a run needs, checked before anything is read or written."""
    if args.fov_deg is not None and args.camera is not None:
        raise InputError("--camera and --fov-deg both give the camera: use one")
    if args.fov_deg is not None and not 1.0 <= args.fov_deg <= 170.0:
        raise InputError(f"--fov-deg={args.fov_deg} must be in [1, 170] degrees")
    if args.bop is not None and args.obj_id is None:
        raise InputError("--bop needs --obj-id N, the object's id in the BOP dataset")
    if args.obj_id is not None and args.obj_id < 1:
        raise InputError(f"--obj-id={args.obj_id} must be a positive integer")
    if args.onnx is not None and args.model is not None:
        raise InputError("--model and --onnx both give the model: use one")
    if args.refine and not args.nerf:
        raise InputError("--refine needs --nerf, the fitted NeRF folder the model was trained from (data/nerf)")


def _load_detector(args):
    """The torch model of --model (default data/check/model.pt) or the onnxruntime one of --onnx."""
    if args.onnx is not None:
        from drwlc.onnx_detr import load_onnx

        return load_onnx(args.onnx)
    from drwlc.detr.inference import load_model

    path = args.model or DEFAULT_MODEL
    if not Path(path).is_file():
        raise InputError(f"{path}: model checkpoint not found")
    return load_model(path)


def _image_camera(args, user_camera, model, width: int, height: int):
    """The intrinsics of one image: --camera (checked against the image), --fov-deg, or the
    model's training camera (None when unknown)."""
    from drwlc.camera import model_camera
    from drwlc.poses import Intrinsics

    if user_camera is not None:
        user_camera.check_image(width, height, args.camera)
        return user_camera
    if args.fov_deg is not None:
        return Intrinsics.from_fov((width, height), args.fov_deg)
    return model_camera(model, width, height)


@contextlib.contextmanager
def staged_files(folder: str | os.PathLike):
    """Yield a temporary folder whose files move into `folder` only if the block succeeds
    (files already in `folder` and not written again are kept; none is half-written)."""
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.", suffix=".tmp"))
    try:
        yield tmp
        folder.mkdir(parents=True, exist_ok=True)
        for f in sorted(tmp.iterdir()):
            os.replace(f, folder / f.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def _cleared_on_error(bar):
    """A progress bar that is wiped from the terminal when the run fails, so the error is the
    only line left."""
    try:
        yield bar
    except BaseException:
        bar.leave = False
        bar.close()
        raise
    bar.close()


def detect(args) -> int:
    from tqdm import tqdm

    from drwlc.camera import add_Rt, gamma_scale as camera_gamma_scale, read_camera
    from drwlc.detr.inference import predict
    from drwlc.io import read_rgb, write_json
    from drwlc.overlay import pose_inset

    _check_detect_options(args)
    user_camera = read_camera(args.camera) if args.camera is not None else None
    model = _load_detector(args)
    if args.bop is not None and user_camera is None and args.fov_deg is None and getattr(model, "fov_deg", None) is None:
        raise InputError("--bop: the model does not know its training camera; give --camera or --fov-deg")
    files = collect_images(args.inputs)
    bop_ids = None
    if args.bop is not None:
        from drwlc.bop import bop_image_ids

        bop_ids = dict(enumerate(bop_image_ids(files), start=1))
    renderer = refiner = None
    if args.nerf:
        from drwlc.nerf import load_renderer

        renderer = load_renderer(args.nerf)
    if args.refine:
        from drwlc.refine import RefineConfig, Refiner, check_nerf

        check_nerf(model, args.nerf)
        refiner = Refiner(renderer, RefineConfig())
    top_k = max(args.top_k, 1 + refiner.cfg.query_starts) if refiner is not None else args.top_k
    results, times, failed = [], {}, 0
    bar = tqdm(total=len(files), desc="detect", unit="image", disable=len(files) < 2)
    with (staged_files(args.overlay) if args.overlay else contextlib.nullcontext()) as overlay_dir, \
            _cleared_on_error(bar):
        for image_id, path in enumerate(files, start=1):
            try:
                rgb = read_rgb(path)
            except InputError as e:
                print(f"error: {e}", file=sys.stderr)
                failed += 1
                bar.update(1)
                continue
            intr = _image_camera(args, user_camera, model, rgb.shape[1], rgb.shape[0])
            start = time.perf_counter()
            dets = predict(model, [rgb], score_threshold=args.score_threshold, top_k=top_k, image_ids=[image_id])
            seconds = time.perf_counter() - start
            # The inset renders the model's own viewpoint (its gamma, its camera), before scaling.
            inset = pose_inset(renderer, dets[0], getattr(model, "fov_deg", None) or 40.0) \
                if renderer is not None and dets else None
            start = time.perf_counter()
            scale = camera_gamma_scale(model, intr)
            for d in dets:
                d["gamma"] *= scale
                for h in d.get("hypotheses", []):
                    h["gamma"] *= scale
                if intr is not None:
                    add_Rt(d, intr)
                d["file_name"] = str(path)
            if refiner is not None and dets:
                if intr is None:
                    raise InputError("--refine: the model does not know its training camera; give --camera or --fov-deg")
                dets = refiner.refine_image_results(rgb, dets, intr) + dets[1:]
            dets = dets[:args.top_k]
            times[image_id] = seconds + time.perf_counter() - start  # BOP: the image's time, reading excluded
            results += dets
            if overlay_dir is not None:
                from drwlc.io import write_png
                from drwlc.overlay import draw_detections

                write_png(overlay_dir / f"{path.stem}.png", draw_detections(rgb, dets, inset=inset))
            bar.update(1)
        if args.bop is not None:
            _write_bop(args, results, bop_ids, times)
        write_json(args.out, results)
    print(f"{len(results)} detections in {len(files) - failed} images -> {args.out}"
          + (f", {args.bop}" if args.bop else "") + (f"; {failed} unreadable" if failed else ""), file=sys.stderr)
    return 1 if failed else 0


def _write_bop(args, results: list[dict], ids: dict, times: dict) -> None:
    from drwlc.bop import result_rows, write_results_csv

    missing = [d["file_name"] for d in results if "R" not in d]
    if missing:
        raise InputError(f"--bop: no camera for {missing[0]} (the model does not know its training camera): "
                         "give --camera or --fov-deg")
    write_results_csv(args.bop, result_rows(results, ids, args.obj_id, times))


def export(args) -> int:
    """Write a checkpoint as ONNX (`drwlc.detr.onnx`)."""
    from drwlc.onnx_detr import export_checkpoint

    if not Path(args.model).is_file():
        raise InputError(f"{args.model}: model checkpoint not found")
    export_checkpoint(args.model, args.onnx)
    print(f"{args.model} -> {args.onnx}", file=sys.stderr)
    return 0


def summary(args) -> int:
    """Print the headline numbers of an evaluate run and where the rest lives; with
    --markdown, the README's results table (`drwlc.docs_tables`)."""
    from drwlc.evaluate import summary_table
    from drwlc.io import read_json

    path = Path(args.metrics)
    metrics = read_json(path, "metrics file", "run `dvc repro` first")
    if args.markdown:
        from drwlc.docs_tables import tables, watch_strategy

        print(tables(metrics, watch_strategy(args.params))["at-a-glance"])
        return 0
    print(summary_table(metrics))
    print(f"\nErrors in degrees. Headline: `dvc metrics show`; every metric: `dvc metrics show {path}`; "
          "tables with the paper's numbers: reports/tables.md, docs/results.md; figures: reports/evaluate/.")
    return 0


DETECT_EPILOG = """\
Writes COCO results, one entry a detection: image_id, file_name, category_id,
bbox (pixels of the original image), score, theta, phi, gamma, and the
object-to-camera pose R (9 numbers, row by row) and t (scene units) in the
OpenCV camera of --camera, --fov-deg or else the model's training camera.
An unreadable image is reported and skipped (exit 1); bad options get one
line, exit 2, and nothing is written. Camera files: docs/conventions.md."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="drwlc", description="drwlc: detect one object and its viewpoint "
                                     "(theta, phi, gamma) with a model the DVC pipeline trained.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    d = sub.add_parser("detect", help="detect the object and its pose in images", epilog=DETECT_EPILOG,
                       description="Detect the object and its viewpoint in images of any size.",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    d.add_argument("inputs", nargs="+", metavar="IMAGES", help="image files and/or folders of images")
    d.add_argument("--model", default=None, metavar="PT", help=f"DETR-DR checkpoint (default {DEFAULT_MODEL})")
    d.add_argument("--onnx", default=None, metavar="FILE", help="run a `drwlc export` model with onnxruntime")
    d.add_argument("--out", default="predictions.json", metavar="JSON",
                   help="COCO results to write (default predictions.json)")
    d.add_argument("--overlay", default=None, metavar="DIR", help="write the images with boxes and poses drawn")
    d.add_argument("--nerf", default=None, metavar="DIR", help="nerf_fit output (data/nerf): render inset")
    d.add_argument("--refine", action="store_true", help="refine the best detection through --nerf")
    d.add_argument("--fov-deg", type=float, default=None, metavar="DEG",
                   help="horizontal field of view of the images' camera")
    d.add_argument("--camera", default=None, metavar="JSON", help="the images' intrinsics (OpenCV or NeRF keys)")
    d.add_argument("--bop", default=None, metavar="CSV", help="also write BOP results (t in mm)")
    d.add_argument("--obj-id", type=int, default=None, metavar="N", help="the object's BOP id (needed with --bop)")
    d.add_argument("--score-threshold", type=float, default=0.5, metavar="S",
                   help="drop detections scored below S (default 0.5)")
    d.add_argument("--top-k", type=int, default=DEFAULT_TOP_K, metavar="K",
                   help=f"keep at most K detections an image (default {DEFAULT_TOP_K})")
    d.set_defaults(func=detect)
    e = sub.add_parser("export", help="export a model as ONNX (for detect --onnx)",
                       description="Write a DETR-DR checkpoint as ONNX (same outputs to 1e-4).")
    e.add_argument("--onnx", required=True, metavar="FILE", help="the .onnx file to write")
    e.add_argument("--model", default=DEFAULT_MODEL, metavar="PT", help=f"checkpoint (default {DEFAULT_MODEL})")
    e.set_defaults(func=export)
    s = sub.add_parser("summary", help="print the headline numbers of evaluate",
                       description="The headline numbers of the last evaluate run.")
    s.add_argument("--metrics", default="reports/evaluate/metrics.json", metavar="JSON",
                   help="evaluate's metrics.json (default in reports/evaluate)")
    s.add_argument("--markdown", action="store_true", help="print the README's results table")
    s.add_argument("--params", default="params.yaml", metavar="YAML",
                   help="for the paper's strategy (default params.yaml)")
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
