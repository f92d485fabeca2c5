"""`drwlc detect`: the object and its pose in image files, as COCO results (and BOP, and overlays).

    drwlc detect IMAGES_OR_FOLDER... [--model data/check/model.pt | --onnx model.onnx]
                 [--out predictions.json] [--overlay DIR] [--camera camera.json | --fov-deg F]
                 [--bop results.csv --obj-id N] [--refine --nerf data/nerf] [--score-threshold S] [--top-k K]

detect writes COCO results (one entry a detection: image_id, file_name, category_id, bbox in
the original image's pixels, score, theta, phi, gamma, and the object-to-camera pose R (9
numbers, row by row) and t (3, scene units) in the OpenCV camera of the images: `--camera`,
`--fov-deg`, or else the model's training camera); `--bop` also writes them as a BOP results
CSV. With `--refine`, each image's best detection is refined by render-and-compare through
the NerfTree of `--nerf` (`drwlc.refine`): its pose, R and t become the refined ones, with a
score, and `refined` says whether the refined pose was kept. Images of any size are resized
as the model needs; the images of a `--camera` with lens distortion are undistorted first
(`drwlc.cli.detector`), and boxes, R, t and overlays are those of the undistorted image. An
unreadable file is reported on stderr, naming it, and skipped; the rest of the folder is still
processed and the exit status is 1. Bad options or a camera that does not fit an image: one
line, exit 2, nothing written.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from drwlc.core.errors import InputError
from drwlc.core.io import list_images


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

    from drwlc.cli.detector import Detector, read_image
    from drwlc.core.io import write_json

    _check_detect_options(args)
    detector = Detector(args.model, onnx=args.onnx, camera=args.camera, fov_deg=args.fov_deg, nerf=args.nerf,
                        refine=args.refine, score_threshold=args.score_threshold, top_k=args.top_k,
                        crop_pose=args.crop_pose)
    if args.bop is not None and not detector.knows_camera:
        raise InputError("--bop: the model does not know its training camera; give --camera or --fov-deg")
    files = collect_images(args.inputs)
    bop_ids = None
    if args.bop is not None:
        from drwlc.formats.bop import bop_image_ids

        bop_ids = dict(enumerate(bop_image_ids(files), start=1))
    results, times, failed = [], {}, []
    bar = tqdm(total=len(files), desc="detect", unit="image", disable=len(files) < 2)
    with (staged_files(args.overlay) if args.overlay else contextlib.nullcontext()) as overlay_dir, \
            _cleared_on_error(bar):
        for image_id, path in enumerate(files, start=1):
            try:
                rgb = read_image(path)
            except InputError as e:
                failed.append(str(e))
                if len(failed) == len(files):  # nothing to detect in: one line, nothing written
                    raise InputError(failed[0] if len(files) == 1 else f"no image could be read ({failed[0]})")
                bar.write(f"warning: {e}", file=sys.stderr)
                bar.update(1)
                continue
            start = time.perf_counter()
            rgb = detector.undistort(rgb, where=str(args.camera))  # a lens's distortion removed (overlays show it)
            dets = detector.results(rgb, image_id, where=str(args.camera), undistorted=True)
            times[image_id] = time.perf_counter() - start  # BOP: the image's time, reading excluded
            for d in dets:
                d["file_name"] = str(path)
            results += dets
            if overlay_dir is not None:
                from drwlc.core.io import write_png
                from drwlc.evaluation.overlay import draw_detections

                inset = detector.inset(dets[0], rgb.shape[1], rgb.shape[0]) if dets else None
                write_png(overlay_dir / f"{path.stem}.png", draw_detections(rgb, dets, inset=inset))
            bar.update(1)
        if args.bop is not None:
            _write_bop(args, results, bop_ids, times)
        write_json(args.out, results)
    print(f"{len(results)} detections in {len(files) - len(failed)} images -> {args.out}"
          + (f", {args.bop}" if args.bop else "") + (f"; {len(failed)} unreadable" if failed else ""),
          file=sys.stderr)
    return 1 if failed else 0


def _write_bop(args, results: list[dict], ids: dict, times: dict) -> None:
    from drwlc.formats.bop import result_rows, write_results_csv

    missing = [d["file_name"] for d in results if "R" not in d]
    if missing:
        raise InputError(f"--bop: no camera for {missing[0]} (the model does not know its training camera): "
                         "give --camera or --fov-deg")
    write_results_csv(args.bop, result_rows(results, ids, args.obj_id, times))


DETECT_EPILOG = """\
Writes COCO results, one entry a detection: image_id, file_name, category_id,
bbox (pixels of the original image), score, theta, phi, gamma, and the
object-to-camera pose R (9 numbers, row by row) and t (scene units) in the
OpenCV camera of --camera, --fov-deg or else the model's training camera.
A --camera with OpenCV distortion (k1, k2, p1, p2, k3) has each image
undistorted first; boxes and poses are then the undistorted image's.
An unreadable image is reported and skipped (exit 1); bad options get one
line, exit 2, and nothing is written. Camera files: docs/conventions.md."""
