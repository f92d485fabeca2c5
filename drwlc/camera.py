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

A user's capture (`drwlc.rig.import_capture`) states its camera in transforms.json the way
nerfstudio and instant-ngp write it (`frame_camera`): ``fl_x, fl_y, cx, cy, w, h`` (NeRF pixel
convention) and optionally OpenCV's ``k1, k2, p1, p2, k3`` distortion, globally or per frame
(a frame's own keys win), or a field of view ``camera_angle_x`` (and ``camera_angle_y``) with
the principal point at the centre. `remap_to_camera` resamples such an image into another
pinhole camera (undistorted, anti-aliased): the rig's square render camera.

A detection's 6-DoF pose without refinement (`detection_Rt`) is
``pose_to_Rt(theta, phi, gamma, 0, u, v, intrinsics)`` at the box centre (u, v), with gamma
first scaled from the model's training camera to this one (`gamma_scale`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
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


DISTORTION_KEYS = ("k1", "k2", "p1", "p2", "k3")  # OpenCV's order (cv2.undistort's distCoeffs)
UNSUPPORTED_MODELS = ("OPENCV_FISHEYE", "EQUIRECTANGULAR", "FISHEYE", "FOV")


@dataclass(frozen=True)
class FrameCamera:
    """One frame's camera in a user's transforms.json: pinhole intrinsics for the image as
    stored, and OpenCV distortion (k1, k2, p1, p2, k3), None when there is none."""

    intrinsics: Intrinsics
    distortion: tuple | None = None

    def widest_square_fov(self) -> float:
        """The widest field of view (degrees) of a square camera with the principal point
        centred that stays inside this image (ignoring distortion)."""
        k = self.intrinsics
        half_x = math.atan(min(k.cx, k.width - k.cx) / k.fx)
        half_y = math.atan(min(k.cy, k.height - k.cy) / k.fy)
        return math.degrees(2.0 * min(half_x, half_y))


def frame_camera(doc: dict, frame: dict, width: int, height: int, where: str) -> FrameCamera:
    """The camera of one frame of a nerfstudio / instant-ngp transforms.json (`doc`, the frame's
    entry `frame`) whose image is `width` x `height`; see the module docstring for the keys.

    Intrinsics stated for another image size of the same shape (a downscaled copy, as
    nerfstudio's images_2 folders) are scaled to the image; another shape, missing
    intrinsics, or numbers that are not a camera's are an InputError naming `where`.
    """
    def value(key):
        return frame.get(key, doc.get(key))

    model = value("camera_model")
    if isinstance(model, str) and model.upper() in UNSUPPORTED_MODELS:
        raise InputError(f"{where}: camera_model {model} is not supported (pinhole, optionally with OpenCV "
                         f"distortion {', '.join(DISTORTION_KEYS)})")
    if value("k4"):
        raise InputError(f"{where}: k4 (fisheye distortion) is not supported (OpenCV {', '.join(DISTORTION_KEYS)} only)")
    w, h = value("w"), value("h")
    for name, v in (("w", w), ("h", h)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not v >= 1):
            raise InputError(f"{where}: {name}={v!r} must be a positive number of pixels")
    w, h = float(w or width), float(h or height)
    fx, fy = value("fl_x"), value("fl_y")
    if fx is None and fy is None:
        fx, fy = _focals_from_angles(value("camera_angle_x"), value("camera_angle_y"), w, h, where)
    fx, fy = (fy if fx is None else fx), (fx if fy is None else fy)  # one focal given: square pixels
    cx, cy = value("cx"), value("cy")
    intr = Intrinsics(int(round(w)), int(round(h)), _number(fx, "fl_x", where), _number(fy, "fl_y", where),
                      w / 2.0 if cx is None else _number(cx, "cx", where),
                      h / 2.0 if cy is None else _number(cy, "cy", where))
    intr.check(where)
    if (intr.width, intr.height) != (width, height):
        if abs(width * intr.height - height * intr.width) > max(intr.width, intr.height):
            raise InputError(f"{where}: intrinsics are for a {intr.width}x{intr.height} image, the image is "
                             f"{width}x{height} (another shape)")
        intr = intr.scaled(width / intr.width, height / intr.height)
        intr = Intrinsics(width, height, intr.fx, intr.fy, intr.cx, intr.cy)
    distortion = tuple(float(_number(value(k) or 0.0, k, where)) for k in DISTORTION_KEYS)
    return FrameCamera(intr, distortion if any(distortion) else None)


def _focals_from_angles(ax, ay, w: float, h: float, where: str) -> tuple[float | None, float | None]:
    """(fx, fy) of the fields of view camera_angle_x / camera_angle_y (radians) across a w x h
    image; one missing: the other's (square pixels); both missing: an InputError."""
    if ax is None and ay is None:
        raise InputError(f"{where}: no intrinsics: needs fl_x, fl_y, cx, cy, w, h or camera_angle_x "
                         f"(in the file or in the frame)")
    for name, v in (("camera_angle_x", ax), ("camera_angle_y", ay)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < math.pi):
            raise InputError(f"{where}: {name}={v!r} must be a number of radians in (0, pi)")
    fx = 0.5 * w / math.tan(ax / 2.0) if ax is not None else None
    fy = 0.5 * h / math.tan(ay / 2.0) if ay is not None else None
    return fx, fy


def _number(v, name: str, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{where}: {name}={v!r} must be a finite number")
    return float(v)


def _source_map(source: FrameCamera, target: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """For each target pixel, the source pixel (OpenCV coordinates) the same ray meets."""
    import cv2

    dist = np.asarray(source.distortion or (0.0,) * len(DISTORTION_KEYS), dtype=np.float64)
    return cv2.initUndistortRectifyMap(source.intrinsics.opencv_matrix(), dist, None, target.opencv_matrix(),
                                       (target.width, target.height), cv2.CV_32FC1)


def remap_to_camera(image: np.ndarray, source: FrameCamera, target: Intrinsics, border: float = 0.0) -> np.ndarray:
    """`image` (H, W[, C], float32) of the `source` camera as the `target` pinhole camera (same
    centre and orientation) would see it: undistorted, area-averaged first where the target
    is coarser (no aliasing), bilinear after; what the source does not show is `border`."""
    import cv2

    src = source.intrinsics
    scale_x, scale_y = min(1.0, target.fx / src.fx), min(1.0, target.fy / src.fy)
    if scale_x < 1.0 or scale_y < 1.0:
        size = (max(1, int(round(src.width * scale_x))), max(1, int(round(src.height * scale_y))))
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
        source = FrameCamera(src.scaled(size[0] / src.width, size[1] / src.height), source.distortion)
    map_x, map_y = _source_map(source, target)
    return cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                     borderValue=(float(border),) * 4)


def reaches_outside(source: FrameCamera, target: Intrinsics) -> bool:
    """True when part of the `target` camera's view lies outside the `source` image."""
    map_x, map_y = _source_map(source, target)
    w, h = source.intrinsics.width, source.intrinsics.height
    return bool((map_x < -0.5).any() or (map_x > w - 0.5).any() or (map_y < -0.5).any() or (map_y > h - 0.5).any())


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

