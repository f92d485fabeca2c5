"""BOP file formats (the BOP toolkit's, https://bop.felk.cvut.cz): results, ground truth, models.

What the BOP toolkit reads and writes, in its units: rotations row by row, translations and
model coordinates in millimetres (this project's scene units are metres: ``MM_PER_UNIT``),
intrinsics as OpenCV's K (the first pixel's centre at (0, 0), `drwlc.geometry.intrinsics.Intrinsics.opencv_matrix`).

* Results (``scene_id,im_id,obj_id,score,R,t,time``, BOP 2019): `write_results_csv`,
  `read_results_csv`; one line a pose estimate, R 9 numbers and t 3 numbers space-separated,
  time the seconds spent on the whole image (the same on every line of an image).
* A test set (BOP-scenewise layout): ``test/<scene_id>/scene_gt.json`` (cam_R_m2c, cam_t_m2c,
  obj_id), ``scene_camera.json`` (cam_K, depth_scale), ``scene_gt_info.json`` (boxes, pixel
  counts, visible fraction), ``rgb/<im_id>.png``, and ``test_targets_bop19.json`` and
  ``camera.json`` at the top (`write_bop_set` from one of our COCO test sets, `read_scene_gt`,
  `read_scene_camera`, `read_test_targets`).
* A model: ``obj_<obj_id>.ply`` in millimetres and ``models_info.json`` (diameter, min_x..,
  size_x..) (`write_bop_model`, `read_models_info`).

Ids: our test sets are one BOP scene (``scene_id`` 1) whose ``im_id`` is the COCO image id.
Every writer is atomic (temporary file, then rename); every reader raises `InputError` naming
the file and the entry that is wrong.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import numpy as np

from drwlc.core.errors import InputError
from drwlc.core.io import atomic_write_text, read_json, read_mask

MM_PER_UNIT = 1000.0  # scene units are metres
HEADER = "scene_id,im_id,obj_id,score,R,t,time"
DEFAULT_SCENE_ID = 1
DEFAULT_OBJ_ID = 1


def write_json(path: str | os.PathLike, doc) -> None:
    """JSON as the BOP toolkit writes it: one line for each top-level entry (an image, a target)."""
    if isinstance(doc, dict):
        body = ",\n".join(f" {json.dumps(str(k))}: {json.dumps(v, sort_keys=True)}" for k, v in doc.items())
        text = "{\n" + body + "\n}\n"
    else:
        text = "[\n" + ",\n".join(f" {json.dumps(v, sort_keys=True)}" for v in doc) + "\n]\n"
    atomic_write_text(path, text)


def obj_name(obj_id: int) -> str:
    return f"obj_{int(obj_id):06d}"


def _num(v: float) -> str:
    return repr(float(v))


def _check_rotation(r: np.ndarray, where: str) -> None:
    if r.shape != (3, 3) or not np.all(np.isfinite(r)):
        raise InputError(f"{where}: R must be 9 finite numbers")


# ---- results CSV ----------------------------------------------------------------------------

def results_csv_text(rows: list[dict]) -> str:
    """The CSV text of pose estimates: dicts with scene_id, im_id, obj_id, score, R (3 x 3 or 9),
    t (3, millimetres) and time (seconds; -1 when unknown)."""
    lines = [HEADER]
    for i, row in enumerate(rows):
        where = f"BOP results row {i}"
        r = np.asarray(row["R"], dtype=np.float64).reshape(-1)
        t = np.asarray(row["t"], dtype=np.float64).reshape(-1)
        if r.size != 9 or t.size != 3 or not (np.all(np.isfinite(r)) and np.all(np.isfinite(t))):
            raise ValueError(f"{where}: R must be 9 and t 3 finite numbers")
        lines.append(",".join([str(int(row["scene_id"])), str(int(row["im_id"])), str(int(row["obj_id"])),
                               _num(row["score"]), " ".join(_num(v) for v in r), " ".join(_num(v) for v in t),
                               _num(row.get("time", -1.0))]))
    return "\n".join(lines) + "\n"


def write_results_csv(path: str | os.PathLike, rows: list[dict]) -> None:
    """Write pose estimates as a BOP 2019 results CSV, atomically (see `results_csv_text`)."""
    atomic_write_text(path, results_csv_text(rows))


def read_results_csv(path: str | os.PathLike) -> list[dict]:
    """The pose estimates of a BOP results CSV: dicts with scene_id, im_id, obj_id (int), score,
    time (float), R (3, 3) and t (3,) in millimetres, as the BOP toolkit reads them."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: BOP results file not found")
    rows = []
    for n, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip() or (n == 1 and HEADER in line):
            continue
        elems = line.split(",")
        where = f"{path}: line {n}"
        if len(elems) != 7:
            raise InputError(f"{where}: expected 7 comma-separated fields ({HEADER}), got {len(elems)}")
        try:
            row = {"scene_id": int(elems[0]), "im_id": int(elems[1]), "obj_id": int(elems[2]),
                   "score": float(elems[3]), "R": np.array([float(v) for v in elems[4].split()]),
                   "t": np.array([float(v) for v in elems[5].split()]), "time": float(elems[6])}
        except ValueError:
            raise InputError(f"{where}: a field is not a number") from None
        if row["R"].size != 9 or row["t"].size != 3:
            raise InputError(f"{where}: R needs 9 numbers and t 3, got {row['R'].size} and {row['t'].size}")
        row["R"] = row["R"].reshape(3, 3)
        rows.append(row)
    return rows


def result_rows(results: list[dict], ids: dict, obj_id: int, times: dict | None = None,
                mm_per_unit: float = MM_PER_UNIT) -> list[dict]:
    """BOP rows of COCO results that carry R (9) and t (3, scene units).

    `ids` maps each result's image_id to its (scene_id, im_id); `times` maps image_id to the
    seconds spent on that image (-1 when absent), written on every line of the image."""
    rows = []
    for det in results:
        if "R" not in det or "t" not in det:
            raise ValueError(f"result of image {det['image_id']} has no R, t")
        scene_id, im_id = ids[det["image_id"]]
        rows.append({"scene_id": scene_id, "im_id": im_id, "obj_id": int(obj_id), "score": float(det["score"]),
                     "R": det["R"], "t": np.asarray(det["t"], dtype=np.float64) * mm_per_unit,
                     "time": float((times or {}).get(det["image_id"], -1.0))})
    return rows


def bop_image_ids(paths: list, default_scene_id: int = DEFAULT_SCENE_ID) -> list[tuple[int, int]]:
    """(scene_id, im_id) of each image path, in order.

    An image in BOP layout (``.../<scene_id>/rgb/<im_id>.png``, also ``gray/``) gets the ids its
    path names; otherwise scene `default_scene_id` and the image's running number from 1 (the
    ``image_id`` of drwlc's COCO results, which is the ``im_id`` of our test sets' BOP layout).
    """
    out = []
    for n, p in enumerate(paths, start=1):
        p = Path(p)
        parent = p.parent
        if parent.name in ("rgb", "gray") and parent.parent.name.isdigit() and p.stem.isdigit():
            out.append((int(parent.parent.name), int(p.stem)))
        else:
            out.append((int(default_scene_id), n))
    seen: dict = {}
    for p, key in zip(paths, out):
        if key in seen:
            raise InputError(f"{p}: scene {key[0]} image {key[1]} is also {seen[key]}")
        seen[key] = p
    return out


# ---- ground truth of a test set -------------------------------------------------------------

def _keyed(doc, path: Path, what: str) -> dict:
    if not isinstance(doc, dict):
        raise InputError(f"{path}: expected a JSON object keyed by image id ({what})")
    out = {}
    for k, v in doc.items():
        try:
            out[int(k)] = v
        except ValueError:
            raise InputError(f"{path}: key {k!r} is not an image id") from None
    return out


def write_scene_gt(path: str | os.PathLike, scene_gt: dict) -> None:
    """scene_gt.json: {im_id: [{cam_R_m2c (9), cam_t_m2c (3, mm), obj_id}]}."""
    doc = {}
    for im_id in sorted(scene_gt):
        doc[str(int(im_id))] = [{"cam_R_m2c": [float(v) for v in np.asarray(g["cam_R_m2c"]).reshape(-1)],
                                 "cam_t_m2c": [float(v) for v in np.asarray(g["cam_t_m2c"]).reshape(-1)],
                                 "obj_id": int(g["obj_id"])} for g in scene_gt[im_id]]
    write_json(path, doc)


def read_scene_gt(path: str | os.PathLike) -> dict:
    """{im_id: [{cam_R_m2c (3, 3), cam_t_m2c (3,) mm, obj_id}]} of a scene_gt.json."""
    path = Path(path)
    out = _keyed(read_json(path, "BOP scene_gt.json"), path, "scene_gt")
    for im_id, gts in out.items():
        if not isinstance(gts, list):
            raise InputError(f"{path}: image {im_id}: expected a list of objects")
        for i, g in enumerate(gts):
            where = f"{path}: image {im_id} object {i}"
            try:
                r = np.asarray(g["cam_R_m2c"], dtype=np.float64).reshape(3, 3)
                t = np.asarray(g["cam_t_m2c"], dtype=np.float64).reshape(3)
                obj = int(g["obj_id"])
            except (KeyError, TypeError, ValueError):
                raise InputError(f"{where}: needs cam_R_m2c (9), cam_t_m2c (3) and obj_id") from None
            _check_rotation(r, where)
            gts[i] = {**g, "cam_R_m2c": r, "cam_t_m2c": t, "obj_id": obj}
    return out


def write_scene_camera(path: str | os.PathLike, scene_camera: dict) -> None:
    """scene_camera.json: {im_id: {cam_K (9, OpenCV), depth_scale}}."""
    doc = {str(int(k)): {"cam_K": [float(v) for v in np.asarray(c["cam_K"]).reshape(-1)],
                         "depth_scale": float(c.get("depth_scale", 1.0))}
           for k, c in sorted(scene_camera.items())}
    write_json(path, doc)


def read_scene_camera(path: str | os.PathLike) -> dict:
    """{im_id: {cam_K (3, 3), depth_scale}} of a scene_camera.json."""
    path = Path(path)
    out = _keyed(read_json(path, "BOP scene_camera.json"), path, "scene_camera")
    for im_id, c in out.items():
        try:
            k = np.asarray(c["cam_K"], dtype=np.float64).reshape(3, 3)
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{path}: image {im_id}: needs cam_K (9 numbers)") from None
        out[im_id] = {**c, "cam_K": k}
    return out


def write_test_targets(path: str | os.PathLike, targets: list[dict]) -> None:
    """test_targets_bop19.json: [{scene_id, im_id, obj_id, inst_count}]."""
    write_json(path, [{"im_id": int(t["im_id"]), "inst_count": int(t["inst_count"]), "obj_id": int(t["obj_id"]),
                       "scene_id": int(t["scene_id"])} for t in targets])


def read_test_targets(path: str | os.PathLike) -> list[dict]:
    path = Path(path)
    doc = read_json(path, "BOP test targets")
    if not isinstance(doc, list) or not all(isinstance(t, dict) for t in doc):
        raise InputError(f"{path}: expected a list of {{scene_id, im_id, obj_id, inst_count}}")
    for i, t in enumerate(doc):
        missing = [k for k in ("scene_id", "im_id", "obj_id", "inst_count") if k not in t]
        if missing:
            raise InputError(f"{path}: target {i} lacks {', '.join(missing)}")
    return doc


def _int_box(b) -> list[int]:
    return [int(round(float(v))) for v in b]


def write_bop_set(set_dir: str | os.PathLike, out_dir: str | os.PathLike, obj_id: int = DEFAULT_OBJ_ID,
                  scene_id: int = DEFAULT_SCENE_ID, mm_per_unit: float = MM_PER_UNIT) -> None:
    """One of our COCO test sets (``annotations.json`` whose annotations carry R, t and images K)
    in BOP layout under `out_dir` (see the module docstring). Images are hard-linked (copied
    where links fail); the folder appears whole or not at all."""
    from drwlc.core.io import atomic_dir
    from drwlc.formats.coco import read_labels

    set_dir = Path(set_dir)
    labels = read_labels(set_dir / "annotations.json")
    by_image: dict[int, list[dict]] = {}
    for ann in labels["annotations"]:
        if "R" not in ann or "t" not in ann:
            raise InputError(f"{set_dir / 'annotations.json'}: annotation {ann.get('id')} has no R, t")
        by_image.setdefault(int(ann["image_id"]), []).append(ann)
    scene_gt, scene_camera, scene_info, targets = {}, {}, {}, []
    with atomic_dir(out_dir) as tmp:
        scene = tmp / "test" / f"{int(scene_id):06d}"
        (scene / "rgb").mkdir(parents=True)
        camera = None
        for im in labels["images"]:
            im_id = int(im["id"])
            if "K" not in im:
                raise InputError(f"{set_dir / 'annotations.json'}: image {im_id} has no K")
            k = np.asarray(im["K"], dtype=np.float64).reshape(3, 3)
            scene_camera[im_id] = {"cam_K": k, "depth_scale": 1.0}
            camera = camera or {"cx": float(k[0, 2]), "cy": float(k[1, 2]), "depth_scale": 1.0, "fx": float(k[0, 0]),
                                "fy": float(k[1, 1]), "height": int(im["height"]), "width": int(im["width"])}
            src = set_dir / im["file_name"]
            dst = scene / "rgb" / f"{im_id:06d}{src.suffix}"
            try:
                os.link(src, dst)
            except OSError:
                shutil.copyfile(src, dst)
            anns = by_image.get(im_id, [])
            scene_gt[im_id] = [{"cam_R_m2c": a["R"], "cam_t_m2c": np.asarray(a["t"]) * mm_per_unit,
                                "obj_id": obj_id} for a in anns]
            visib = read_mask(set_dir / im["mask_file"]).sum() if "mask_file" in im else None
            infos = []
            for a in anns:
                fract = float(a.get("visible_fraction", 1.0))
                n_visib = int(visib) if visib is not None and len(anns) == 1 else int(round(a["area"]))
                n_all = int(round(n_visib / fract)) if fract > 0 else 0
                infos.append({"bbox_obj": _int_box(a.get("amodal_bbox", a["bbox"])), "bbox_visib": _int_box(a["bbox"]),
                              "px_count_all": n_all, "px_count_valid": n_all, "px_count_visib": n_visib,
                              "visib_fract": fract})
            scene_info[im_id] = infos
            if anns:
                targets.append({"scene_id": scene_id, "im_id": im_id, "obj_id": obj_id, "inst_count": len(anns)})
        write_scene_gt(scene / "scene_gt.json", scene_gt)
        write_scene_camera(scene / "scene_camera.json", scene_camera)
        write_json(scene / "scene_gt_info.json", {str(k): v for k, v in sorted(scene_info.items())})
        write_test_targets(tmp / "test_targets_bop19.json", targets)
        if camera is not None:  # the dataset's camera (BOP: for rendering), also a `drwlc detect --camera` file
            write_json(tmp / "camera.json", camera)


# ---- models ---------------------------------------------------------------------------------

def models_info_entry(mesh) -> dict:
    """models_info.json's entry of a mesh already in millimetres: diameter, min_x.., size_x.."""
    lo, hi = mesh.bounds
    size = hi - lo
    return {"diameter": float(mesh.diameter), "min_x": float(lo[0]), "min_y": float(lo[1]), "min_z": float(lo[2]),
            "size_x": float(size[0]), "size_y": float(size[1]), "size_z": float(size[2])}


def write_bop_model(models_dir: str | os.PathLike, mesh, obj_id: int = DEFAULT_OBJ_ID,
                    mm_per_unit: float = MM_PER_UNIT) -> None:
    """``obj_<id>.ply`` and ``models_info.json`` of a mesh in scene units (`drwlc.formats.ply.ObjectMesh`,
    rig frame), written in millimetres."""
    from drwlc.formats.ply import write_ply

    mm = mesh.scaled(mm_per_unit)
    models_dir = Path(models_dir)
    write_ply(models_dir / f"{obj_name(obj_id)}.ply", mm)
    write_json(models_dir / "models_info.json", {str(int(obj_id)): models_info_entry(mm)})


def read_models_info(path: str | os.PathLike) -> dict:
    """{obj_id: {diameter, min_x, .., size_z}} of a models_info.json (millimetres)."""
    path = Path(path)
    out = _keyed(read_json(path, "BOP models_info.json"), path, "models_info")
    for obj_id, info in out.items():
        d = info.get("diameter") if isinstance(info, dict) else None
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d) or d <= 0:
            raise InputError(f"{path}: object {obj_id}: diameter must be a positive number of millimetres")
    return out
