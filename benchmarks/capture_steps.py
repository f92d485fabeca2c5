"""The photos path's first steps alone, scored against the renderer: structure from motion and the masks.

    python benchmarks/capture_steps.py sfm [--work DIR] [--models SIMPLE_PINHOLE PINHOLE SIMPLE_RADIAL OPENCV]
    python benchmarks/capture_steps.py masks [--work DIR] [--segment '{"region_px": 12}']
    python benchmarks/capture_steps.py up [--work DIR]

Both render the person-style capture of `benchmarks/folder_capture.py` into `--work` once
(`drwlc.capture.demo.make_person_capture`, 60 photos of 320 x 240, seed 0; the renderer's
poses and masks in `<work>/truth`). `sfm` runs structure from motion with each camera model and
prints the registered photos, the rotation error of the poses against the renderer's after a
similarity alignment, the camera found and the seconds. `masks` runs it once (cached in
`<work>/sfm.pkl`), orients it as the capture stage does and cuts the masks with
`capture.segment` overridden by `--segment`, and prints their IoU against the renderer's and the
seconds the cut took. `up` prints the error of four ways to find the capture's up axis on the
same SfM poses (the mean camera up vector, the normal of the cameras' right axes, the normal of the
plane of the camera centres, the table plane's normal). Minutes, not the pipeline's tens of minutes.
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from folder_capture import mask_scores, rotation_deg, similarity, truth_poses  # noqa: E402

from drwlc.capture.config import CaptureConfig, SfmConfig  # noqa: E402
from drwlc.capture.demo import make_person_capture  # noqa: E402
from drwlc.capture.sfm import run_sfm  # noqa: E402
from drwlc.core.config import from_params  # noqa: E402


def capture(work: Path) -> Path:
    if not (work / "photos" / "images").is_dir():
        make_person_capture(work / "photos", work / "truth")
    return work / "photos"


def sfm(args) -> None:
    true = truth_poses(args.work / "truth")
    for model in args.models:
        start = time.perf_counter()
        result = run_sfm(capture(args.work), SfmConfig(camera_model=model), progress=False)
        gt = np.stack([true[Path(n).name] for n in result.registered])
        s, r, t = similarity(gt[:, :3, 3], result.c2w[:, :3, 3])
        errors = [rotation_deg(r @ g[:3, :3], e[:3, :3]) for g, e in zip(gt, result.c2w)]
        cam = result.camera
        print(json.dumps({"model": model, "registered": len(result.registered), "photos": len(result.names),
                          "rotation_error_median_deg": round(float(np.median(errors)), 4),
                          "rotation_error_max_deg": round(float(np.max(errors)), 4),
                          "fx": round(cam["fl_x"], 2), "fy": round(cam["fl_y"], 2), "cx": round(cam["cx"], 2),
                          "cy": round(cam["cy"], 2), "k1": cam["k1"],
                          "reprojection_px": round(result.reprojection_error, 3),
                          "seconds": round(time.perf_counter() - start, 1)}), flush=True)


def _cached_sfm(args, cfg):
    cache = args.work / "sfm.pkl"
    if cache.is_file():
        return pickle.loads(cache.read_bytes())
    result = run_sfm(capture(args.work), cfg.sfm, progress=False)
    cache.write_bytes(pickle.dumps(result))
    return result


def up(args) -> None:
    from drwlc.capture.masks import table_plane
    from drwlc.capture.orient import orientation, up_axis

    cfg = from_params(CaptureConfig, {"source": "photos", "folder": str(capture(args.work))}, "capture")
    result = _cached_sfm(args, cfg)
    true = truth_poses(args.work / "truth")
    gt = np.stack([true[Path(n).name] for n in result.registered])
    _, r, _ = similarity(gt[:, :3, 3], result.c2w[:, :3, 3])
    truth_up = r @ [0.0, 0.0, 1.0]  # the renderer's up in the SfM world
    c2ws = result.c2w
    mean_up = c2ws[:, :3, 1].mean(0)
    right_normal = np.linalg.svd(c2ws[:, :3, 0], full_matrices=False)[2][2]
    plane, _ = up_axis(c2ws, "capture")
    similar, _ = orientation(c2ws)
    distance = float(np.median(np.linalg.norm(similar.c2w(c2ws)[:, :3, 3], axis=1)))
    plane_found = table_plane(similar.points(result.points), distance, cfg.segment.table_tolerance)
    table = similar.rotation.T @ plane_found.normal

    def error(v):
        v = np.asarray(v) / np.linalg.norm(v)
        return round(float(np.degrees(np.arccos(min(1.0, abs(float(v @ truth_up)))))), 3)

    print(json.dumps({"mean camera up": error(mean_up), "normal of the cameras' right axes": error(right_normal),
                      "camera plane": error(plane), "table plane": error(table)}))


def masks(args) -> None:
    from drwlc.capture.masks import geometry_masks
    from drwlc.capture.photos import up_from_table
    from drwlc.core.io import read_rgba, write_png
    from drwlc.formats.transforms_json import frame_camera

    folder = capture(args.work)
    cfg = from_params(CaptureConfig, {"source": "photos", "folder": str(folder), "segment": json.loads(args.segment)},
                      "capture")
    result = _cached_sfm(args, cfg)
    similar, _ = up_from_table(result.c2w, result.points, cfg.scale, cfg.norm_radius, cfg.segment.table_tolerance,
                               str(folder))
    camera = frame_camera(result.camera, {}, result.camera["w"], result.camera["h"], str(folder))
    photos = [read_rgba(result.folder / name)[0] for name in result.registered]
    start = time.perf_counter()
    cut, report = geometry_masks(photos, camera, np.round(similar.c2w(result.c2w), 10), similar.points(result.points),
                                 result.observations, cfg.segment, progress=False)
    seconds = time.perf_counter() - start
    out = args.work / "cut"
    for name, mask in zip(result.registered, cut):
        write_png(out / "masks" / f"{Path(name).stem}.png", np.clip(np.round(mask * 255.0), 0, 255).astype(np.uint8))
    print(json.dumps({"segment": json.loads(args.segment), **mask_scores(out, args.work / "truth"),
                      "object_points": report["object_points"], "object_size": report["object_size"],
                      "seconds": round(seconds, 1)}))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="step", required=True)
    a = sub.add_parser("sfm")
    a.add_argument("--models", nargs="+", default=["SIMPLE_PINHOLE", "PINHOLE", "SIMPLE_RADIAL", "OPENCV"])
    b = sub.add_parser("masks")
    b.add_argument("--segment", default="{}", help="capture.segment overrides, as JSON")
    c = sub.add_parser("up")
    for p in (a, b, c):
        p.add_argument("--work", type=Path, default=Path("/tmp/drwlc-capture-steps"))
    args = ap.parse_args(argv)
    args.work.mkdir(parents=True, exist_ok=True)
    {"sfm": sfm, "masks": masks, "up": up}[args.step](args)


if __name__ == "__main__":
    main()
