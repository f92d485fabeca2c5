"""The user's camera: intrinsics files, and what a detection's pose means in that camera.

A camera file is a JSON object with the image size and the pinhole intrinsics in pixels, in
one of two spellings, each with its own tools' pixel convention:

* ``fx, fy, cx, cy, width, height``: OpenCV's (``cv2.calibrateCamera``, ROS ``camera_info``,
  BOP's ``camera.json``): the first pixel's centre is (0, 0);
* ``fl_x, fl_y, cx, cy, w, h``: the NeRF tools' (instant-ngp, nerfstudio ``transforms.json``,
  COLMAP): the first pixel's centre is (0.5, 0.5).

Both become a `drwlc.poses.Intrinsics` (the NeRF convention: pixel (i, j) has its centre at
(i + 0.5, j + 0.5)), so a principal point is read as the file's tools mean it. Extra keys
(distortion, ``camera_angle_x``, frames) are ignored; a missing key, a value that is not a
camera's, or a principal point outside the image is an `InputError` naming the file.

A detection's 6-DoF pose without refinement (`detection_Rt`) is
``pose_to_Rt(theta, phi, gamma, 0, u, v, intrinsics)`` at the box centre (u, v), with gamma
first scaled from the model's training camera to this one (`gamma_scale`).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from drwlc.errors import InputError
from drwlc.io import read_json
from drwlc.poses import Intrinsics, pose_to_Rt

OPENCV_KEYS = ("fx", "fy", "cx", "cy", "width", "height")
NERF_KEYS = ("fl_x", "fl_y", "cx", "cy", "w", "h")


def read_camera(path: str | os.PathLike) -> Intrinsics:
    """The intrinsics of a camera file (see the module docstring); InputError naming the problem."""
    path = Path(path)
    doc = read_json(path, "camera file")
    if not isinstance(doc, dict):
        raise InputError(f"{path}: expected a JSON object with {', '.join(OPENCV_KEYS)}")
    nerf = "fl_x" in doc or ("fx" not in doc and ("w" in doc or "fl_y" in doc))
    keys = NERF_KEYS if nerf else OPENCV_KEYS
    missing = [k for k in keys if k not in doc]
    if missing:
        raise InputError(f"{path}: camera file lacks {', '.join(missing)} (needs {', '.join(keys)}, "
                         f"or {', '.join(OPENCV_KEYS if nerf else NERF_KEYS)})")
    fx, fy, cx, cy, width, height = (doc[k] for k in keys)
    for name, v in zip(keys, (fx, fy, cx, cy)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError(f"{path}: {name}={v!r} must be a finite number of pixels")
    for name, v in zip(keys[4:], (width, height)):
        if isinstance(v, float) and v.is_integer():
            v = int(v)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise InputError(f"{path}: {name}={v!r} must be a positive integer number of pixels")
    width, height = int(width), int(height)
    shift = 0.0 if nerf else 0.5
    intr = Intrinsics(width, height, float(fx), float(fy), float(cx) + shift, float(cy) + shift)
    intr.check(str(path))
    if not (0.0 < intr.cx < width and 0.0 < intr.cy < height):
        raise InputError(f"{path}: principal point ({cx}, {cy}) lies outside the {width}x{height} image")
    return intr


def camera_dict(intr: Intrinsics) -> dict:
    """A camera file's content (OpenCV spelling) for `intr`: `read_camera` reads it back exactly."""
    k = intr.opencv_matrix()
    return {"fx": intr.fx, "fy": intr.fy, "cx": float(k[0, 2]), "cy": float(k[1, 2]),
            "width": intr.width, "height": intr.height}


def intrinsics_from_opencv(k, width: int, height: int) -> Intrinsics:
    """Intrinsics of an OpenCV / BOP matrix K (3 x 3 or 9 numbers row by row) for a width x height image."""
    k = np.asarray(k, dtype=np.float64).reshape(3, 3)
    return Intrinsics(int(width), int(height), float(k[0, 0]), float(k[1, 1]), float(k[0, 2]) + 0.5,
                      float(k[1, 2]) + 0.5)


def model_camera(model, width: int, height: int) -> Intrinsics | None:
    """The camera a model's gamma refers to for a width x height image: its training field of
    view across the image's longer side, square pixels, the principal point at the centre
    (None when the model does not know its training camera)."""
    fov = getattr(model, "fov_deg", None)
    if fov is None:
        return None
    f = 0.5 * max(width, height) / math.tan(math.radians(fov) / 2)
    return Intrinsics(int(width), int(height), f, f, width / 2.0, height / 2.0)


def gamma_scale(model, intr: Intrinsics | None) -> float:
    """Factor from the model's gamma (its training camera, `model_camera`) to a camera `intr`.

    The model reads distance from apparent size, so the distance scales with the focal length:
    sqrt(fx fy) / f_model (1 when either camera is unknown).
    """
    ref = model_camera(model, intr.width, intr.height) if intr is not None else None
    if ref is None:
        return 1.0
    return math.sqrt(intr.fx * intr.fy) / ref.fx


def detection_Rt(det: dict, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """(R (3, 3), t (3,)) of a COCO result whose gamma is already in `intr`'s camera: the
    viewpoint seen along the ray through the box centre, no roll."""
    x, y, w, h = (float(v) for v in det["bbox"])
    r, t = pose_to_Rt(float(det["theta"]), float(det["phi"]), float(det["gamma"]), 0.0, x + w / 2.0, y + h / 2.0,
                      intr)
    return r, t


def add_Rt(det: dict, intr: Intrinsics) -> dict:
    """`det` with ``R`` (9 numbers, row by row) and ``t`` (3, scene units) of `detection_Rt`."""
    r, t = detection_Rt(det, intr)
    det["R"] = [float(v) for v in r.reshape(-1)]
    det["t"] = [float(v) for v in t]
    return det


def labels_intrinsics(labels: dict) -> dict:
    """{image_id: Intrinsics} of a COCO labels dict whose images carry ``K`` (OpenCV, as the
    testsets stage writes them); images without K are left out."""
    return {int(im["id"]): intrinsics_from_opencv(im["K"], im["width"], im["height"])
            for im in labels["images"] if "K" in im}


def with_Rt(results: list[dict], intrinsics: dict, model=None) -> list[dict]:
    """Copies of COCO results with ``R`` and ``t`` in the camera of each one's image
    (`intrinsics`: {image_id: Intrinsics}), gamma first scaled from `model`'s training camera to
    that camera (`gamma_scale`; no scaling without a model). For evaluate: ``with_Rt(results,
    labels_intrinsics(labels), model)``, then `drwlc.metrics.score` with the model points."""
    out = []
    for det in results:
        intr = intrinsics[int(det["image_id"])]
        d = dict(det)
        d["gamma"] = float(d["gamma"]) * (gamma_scale(model, intr) if model is not None else 1.0)
        out.append(add_Rt(d, intr))
    return out

