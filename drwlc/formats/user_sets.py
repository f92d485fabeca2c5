"""Your own test images (`evaluate.extra_sets`): folders under ``data/extra_sets/<name>/`` scored
like the built-in sets.

A folder is one of:

* **COCO**: ``annotations.json`` (images with ``file_name`` relative to the folder, annotations
  with ``bbox`` [x, y, w, h] in pixels) and the images. A pose is optional: ``theta``, ``phi``,
  ``gamma`` on an annotation, or ``R`` (9 numbers, row by row) and ``t`` (3, scene units) with
  the image's ``K`` (9 numbers, OpenCV), from which the viewpoint is derived
  (`drwlc.geometry.pose6d.Rt_to_pose`). Without a pose, the set scores detection only. Any COCO labelling
  tool writes this (docs/your-object.md shows how).
* **BOP**: one scene folder (``scene_gt.json``, ``scene_camera.json``, ``rgb/``, and for the
  boxes ``scene_gt_info.json`` or ``mask_visib/``), or a split folder of such scenes. Object 1's
  instances are the object; t in millimetres.

Bad input gets one line naming the file: a folder that is neither, an annotation without a box,
a pose that is not a rotation, an image that is missing.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from drwlc.core.errors import InputError

POSE_KEYS = ("theta", "phi", "gamma")


def extra_set_names(folder: Path, wanted) -> list[str]:
    """The subfolders of `folder` to score: all of them (`wanted` "all") or the names listed."""
    folder = Path(folder)
    present = sorted(p.name for p in folder.iterdir() if p.is_dir()) if folder.is_dir() else []
    if wanted == "all":
        return present
    missing = [n for n in wanted if n not in present]
    if missing:
        raise InputError(f"{folder / missing[0]}: evaluate.extra_sets names a folder that is not there")
    return list(wanted)


def load_extra_set(folder: Path) -> dict:
    """The COCO labels (pose fields where there are poses) of a COCO or BOP folder."""
    folder = Path(folder)
    if (folder / "annotations.json").is_file():
        return _coco_labels(folder)
    scenes = [folder] if (folder / "scene_gt.json").is_file() else \
        sorted(p for p in folder.iterdir() if (p / "scene_gt.json").is_file()) if folder.is_dir() else []
    if scenes:
        return _bop_labels(folder, scenes)
    raise InputError(f"{folder}: neither a COCO set (annotations.json) nor a BOP scene (scene_gt.json)")


def _coco_labels(folder: Path) -> dict:
    from drwlc.formats.coco import DEFAULT_CATEGORIES, read_labels
    from drwlc.geometry.pose6d import check_rotation

    path = folder / "annotations.json"
    labels = read_labels(path, require_pose=False)
    # One object to find: every annotation is of drwlc's one category, whatever the tool called it.
    labels["categories"] = DEFAULT_CATEGORIES
    images = {int(im["id"]): im for im in labels["images"]}
    for im in labels["images"]:
        if not (folder / im["file_name"]).is_file():
            raise InputError(f"{path}: image {im['id']}: {folder / im['file_name']} not found")
    for ann in labels["annotations"]:
        where = f"{path}: annotation {ann.get('id')}"
        box = ann.get("bbox")
        if not isinstance(box, list) or len(box) != 4 or not all(isinstance(v, (int, float)) for v in box) \
                or box[2] <= 0 or box[3] <= 0:
            raise InputError(f"{where}: needs a bbox [x, y, w, h] with w, h > 0")
        ann.update(category_id=1, area=ann.get("area", box[2] * box[3]), iscrowd=ann.get("iscrowd", 0))
        if "R" in ann or "t" in ann:
            r, t = np.asarray(ann.get("R", []), dtype=np.float64), np.asarray(ann.get("t", []), dtype=np.float64)
            if r.size != 9 or t.size != 3:
                raise InputError(f"{where}: R needs 9 numbers and t 3")
            check_rotation(r.reshape(3, 3), f"{where} R")
            if not all(k in ann for k in POSE_KEYS):
                ann.update(_viewpoint(r.reshape(3, 3), t, images.get(int(ann["image_id"]), {}), where))
    return labels


def _viewpoint(r: np.ndarray, t: np.ndarray, image: dict, where: str) -> dict:
    """theta, phi, gamma of (R, t) seen by the image's camera K."""
    from drwlc.geometry.intrinsics import intrinsics_from_opencv
    from drwlc.geometry.pose6d import Rt_to_pose

    if "K" not in image:
        raise InputError(f"{where}: R, t without the image's K (9 numbers, OpenCV) to read the viewpoint from")
    intr = intrinsics_from_opencv(np.asarray(image["K"], dtype=np.float64).reshape(3, 3), int(image["width"]),
                                  int(image["height"]))
    pose = Rt_to_pose(r, t, intr)
    return {k: float(pose[k]) for k in POSE_KEYS}


def _bop_labels(folder: Path, scenes: list[Path]) -> dict:
    """COCO labels of BOP scenes (object 1), boxes from scene_gt_info.json or mask_visib/."""
    from drwlc.core.io import read_gray, read_rgb
    from drwlc.formats.bop import DEFAULT_OBJ_ID, MM_PER_UNIT, read_scene_camera, read_scene_gt
    from drwlc.formats.coco import CocoBuilder
    from drwlc.geometry.boxes import mask_to_box

    coco = CocoBuilder(info={"description": f"BOP set {folder}"})
    for scene in scenes:
        gt, cams = read_scene_gt(scene / "scene_gt.json"), read_scene_camera(scene / "scene_camera.json")
        info_path = scene / "scene_gt_info.json"
        info = json.loads(info_path.read_text()) if info_path.is_file() else {}
        for im_id in sorted(gt, key=int):
            rgb = next((p for p in sorted((scene / "rgb").glob(f"{int(im_id):06d}.*"))), None)
            if rgb is None:
                raise InputError(f"{scene / 'rgb'}: image {int(im_id):06d} not found")
            if im_id not in cams:
                raise InputError(f"{scene / 'scene_camera.json'}: no camera for image {im_id}")
            k = cams[im_id]["cam_K"]
            height, width = read_rgb(rgb).shape[:2]
            image_id = coco.add_image(str(rgb.relative_to(folder)), width, height, K=k.tolist())
            for n, g in enumerate(gt[im_id]):
                if g["obj_id"] != DEFAULT_OBJ_ID:
                    continue
                where = f"{scene / 'scene_gt.json'}: image {im_id} object {n}"
                box = (info.get(str(im_id)) or info.get(im_id) or [{}] * (n + 1))[n].get("bbox_visib")
                mask = scene / "mask_visib" / f"{int(im_id):06d}_{n:06d}.png"
                if box is None and mask.is_file():
                    box = mask_to_box(read_gray(mask, "mask") > 127)
                if box is None or min(box[2], box[3]) <= 0:
                    raise InputError(f"{where}: no box (scene_gt_info.json bbox_visib or mask_visib/)")
                r, t = g["cam_R_m2c"], g["cam_t_m2c"] / MM_PER_UNIT
                view = _viewpoint(r, t, {"K": k.tolist(), "width": width, "height": height}, where)
                coco.add_annotation(image_id, [float(v) for v in box], view["theta"], view["phi"], view["gamma"],
                                    R=[float(v) for v in r.reshape(-1)], t=[float(v) for v in t])
    return coco.to_dict()
