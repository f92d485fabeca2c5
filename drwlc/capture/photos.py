"""Photos in: a folder of images alone made into a capture folder the folder path imports.

`prepare_photos` runs structure from motion (`drwlc.capture.sfm`), orients the result
(`drwlc.capture.orient`; up from the table the object stands on where one is found, it is the
object's own up: measured 0.03 degrees from the truth on the person-style capture against 1.9 for
the camera plane's normal), cuts the masks from the geometry where the folder gives none
(`drwlc.capture.masks`) and writes, atomically, a nerfstudio-style folder:

    transforms.json   the registered photos' poses in the rig frame (z up, origin where the
                      cameras look, median camera distance the rig radius or capture.scale's
                      metres) and the camera (OPENCV keys)
    images/           the registered photos
    masks/            the object's masks (geometry's, or the user's copied)
    points.ply        the sparse points in the rig frame, coloured
    sfm.json          the registration's report (also reports/capture/sfm.json)
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drwlc.capture.folder import MASK_SUFFIXES
from drwlc.capture.masks import MAX_TILT_DEG, table_plane
from drwlc.capture.orient import orientation
from drwlc.capture.sfm import run_sfm
from drwlc.core.errors import InputError
from drwlc.core.io import read_gray, read_rgba, write_json, write_png
from drwlc.formats.ply import write_point_cloud
from drwlc.formats.transforms_json import frame_camera


def given_masks(folder: Path, names: list[str]) -> dict[str, Path] | None:
    """The user's mask files for `names` (a ``masks/`` folder beside the photos, a file of each
    photo's stem), or None when the folder has none; InputError when only some photos have one."""
    folder = Path(folder)
    masks = folder / "masks"
    if not masks.is_dir():
        return None
    found = {}
    for name in names:
        stem = Path(name).stem
        hits = [masks / f"{stem}{s}" for s in MASK_SUFFIXES if (masks / f"{stem}{s}").is_file()]
        if not hits:
            raise InputError(f"{masks}: no mask for {name}; give every photo a mask (same name) or remove masks/")
        found[name] = hits[0]
    return found


def up_from_table(c2ws: np.ndarray, points: np.ndarray, scale, radius: float, tolerance: float, where: str):
    """The similarity of `drwlc.capture.orient.orientation` with up the table's normal when a table
    plane stands under the cameras' look-at point within MAX_TILT_DEG of their up; and its report."""
    similarity, report = orientation(c2ws, scale, radius, where)
    distance = float(np.median(np.linalg.norm(similarity.c2w(c2ws)[:, :3, 3], axis=1)))
    try:
        plane = table_plane(similarity.points(points), distance, tolerance, where=where)
    except InputError as e:
        return similarity, {**report, "table": str(e)}
    up = similarity.rotation.T @ plane.normal  # the table's normal in the capture's own world
    similarity, report = orientation(c2ws, scale, radius, where, given_up=up)
    return similarity, {**report, "up_from": "table plane", "table_tilt_limit_deg": MAX_TILT_DEG}


@dataclass
class Prepared:
    """What `prepare_photos` wrote: its report, the registered photos and the sparse points (rig frame)."""

    report: dict
    names: list
    points: np.ndarray
    colours: np.ndarray


def prepare_photos(cfg, out_dir: Path, progress: bool = True, threads: int = 1) -> Prepared:
    """`out_dir` (module docstring; an empty folder, the caller renames it into place) from the
    photos in `cfg.folder` (`drwlc.capture.config.CaptureConfig`)."""
    from drwlc.capture.masks import geometry_masks

    where = str(cfg.folder)
    result = run_sfm(Path(cfg.folder), cfg.sfm, progress, threads)
    similarity, oriented = up_from_table(result.c2w, result.points, cfg.scale, cfg.norm_radius,
                                         cfg.segment.table_tolerance, where)
    c2ws = np.round(similarity.c2w(result.c2w), 10) + 0.0
    points = similarity.points(result.points)
    camera = frame_camera(result.camera, {}, result.camera["w"], result.camera["h"], where)
    user_masks = given_masks(result.folder.parent if result.folder.name == "images" else result.folder,
                             result.registered)
    photos = [read_rgba(result.folder / name) for name in result.registered]
    has_alpha = any(alpha is not None for _, alpha in photos)
    report = {"source": "photos", "folder": str(cfg.folder), "photos": len(result.names),
              "registered": len(result.registered), "registered_share": len(result.registered) / len(result.names),
              "unregistered": result.unregistered, "reprojection_error_px": result.reprojection_error,
              "points": int(len(points)), "camera": result.camera, "seconds": result.seconds,
              "orientation": {**similarity.to_dict(), **oriented}}
    masks = None
    if cfg.masks == "geometry":  # asked for: the user's masks and alpha are not used
        user_masks, photos = None, [(rgb, None) for rgb, _ in photos]
    if user_masks is not None:
        report["masks"] = {"from": "masks/"}
    elif has_alpha and cfg.masks != "geometry":
        report["masks"] = {"from": "alpha"}
    elif cfg.masks == "white":
        report["masks"] = {"from": "white backdrop"}
    else:
        masks, report["masks"] = geometry_masks([rgb for rgb, _ in photos], camera, c2ws, points,
                                                result.observations, cfg.segment, progress, where)
        report["masks"]["small_masks"] = [result.registered[i] for i in report["masks"]["small_masks"]]
    print(f"sfm: {len(result.registered)} of {len(result.names)} photos registered "
          f"({100 * report['registered_share']:.0f}%), {len(points)} points, reprojection error "
          f"{result.reprojection_error:.2f} px; up from the {oriented['up_from']} "
          f"({oriented['up_to_cameras_deg']:.1f} deg from the cameras' plane)")
    if result.unregistered:
        print(f"sfm: skipped (not registered): {', '.join(result.unregistered)}")
    if masks is not None and report["masks"]["small_masks"]:
        print(f"masks: small cuts (under 30% of the median), check reports/capture/masks.png: "
              f"{', '.join(report['masks']['small_masks'])}")
    frames, out = [], Path(out_dir)
    for i, name in enumerate(result.registered):
        (out / "images" / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(result.folder / name, out / "images" / name)
        if user_masks is not None:
            write_png(out / "masks" / f"{Path(name).stem}.png", read_gray(user_masks[name]))
        elif masks is not None:
            write_png(out / "masks" / f"{Path(name).stem}.png",
                      np.clip(np.round(masks[i] * 255.0), 0, 255).astype(np.uint8))
        frames.append({"file_path": f"images/{name}", "transform_matrix": c2ws[i].tolist()})
    write_json(out / "transforms.json", {**result.camera, "frames": frames})
    write_point_cloud(out / "points.ply", points, result.colours)
    write_json(out / "sfm.json", report)
    return Prepared(report, result.registered, points, result.colours)
