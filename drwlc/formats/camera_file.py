"""Camera files: a JSON object with the image size, the pinhole intrinsics in pixels and,
optionally, OpenCV's lens distortion.

Two spellings of the intrinsics, each with its own tools' pixel convention:

* ``fx, fy, cx, cy, width, height``: OpenCV's (``cv2.calibrateCamera``, ROS ``camera_info``,
  BOP's ``camera.json``): the first pixel's centre is (0, 0);
* ``fl_x, fl_y, cx, cy, w, h``: the NeRF tools' (instant-ngp, nerfstudio ``transforms.json``,
  COLMAP): the first pixel's centre is (0.5, 0.5).

Both become a `drwlc.geometry.intrinsics.Intrinsics` (the NeRF convention), so a principal
point is read as the file's tools mean it.

Distortion (`read_distortion`; the model a capture's transforms.json may carry too,
`drwlc.formats.transforms_json.frame_camera`) is OpenCV's radial and tangential model, the
first five coefficients of ``cv2.calibrateCamera`` (ROS ``plumb_bob``, COLMAP's and nerfstudio's
``OPENCV``): keys ``k1, k2, p1, p2, k3`` (a missing one is 0) or one list ``distortion`` /
``dist_coeffs`` / ``D`` of 4 or 5 numbers in that order. Fisheye models (a ``camera_model`` or
``distortion_model`` naming one, a ``k4``) and OpenCV's longer models (8 or more coefficients)
are refused: undistorting them as the five-coefficient model would be wrong everywhere but near
the centre.

`read_frame_camera` gives a `FrameCamera` (intrinsics and distortion, None without); `read_camera`
the `Intrinsics` of a file without distortion and refuses one with it, so no caller drops a lens's
distortion silently (`drwlc.Detector` undistorts the images of such a camera). Other keys
(``camera_angle_x``, frames) are ignored; a missing key, a value that is not a camera's, or a
principal point outside the image is an `InputError` naming the file.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from drwlc.core.errors import InputError
from drwlc.core.io import read_json
from drwlc.geometry.intrinsics import DISTORTION_KEYS, FrameCamera, Intrinsics

OPENCV_KEYS = ("fx", "fy", "cx", "cy", "width", "height")
NERF_KEYS = ("fl_x", "fl_y", "cx", "cy", "w", "h")
DISTORTION_LISTS = ("distortion", "dist_coeffs", "D")  # OpenCV's order: k1, k2, p1, p2[, k3]
FISHEYE_KEYS = ("k4", "k5", "k6")  # nerfstudio's OPENCV_FISHEYE and OpenCV's rational model
UNSUPPORTED_MODELS = ("OPENCV_FISHEYE", "EQUIRECTANGULAR", "FISHEYE", "FOV", "EQUIDISTANT", "KANNALA_BRANDT",
                      "THIN_PRISM_FISHEYE", "RADIAL_FISHEYE", "SIMPLE_RADIAL_FISHEYE", "FULL_OPENCV",
                      "RATIONAL_POLYNOMIAL")
SUPPORTED = f"pinhole, optionally with OpenCV distortion {', '.join(DISTORTION_KEYS)}"


def _finite(v, name: str, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{where}: {name}={v!r} must be a finite number")
    return float(v)


def read_distortion(value, where: str) -> tuple | None:
    """OpenCV's (k1, k2, p1, p2, k3) from a camera's keys (`value(key)`: the key's value or None),
    None when every coefficient is 0 or none is given; InputError naming `where` for a model
    this is not (module docstring)."""
    for key in ("camera_model", "distortion_model"):
        model = value(key)
        if isinstance(model, str) and model.upper() in UNSUPPORTED_MODELS:
            raise InputError(f"{where}: {key} {model} is not supported ({SUPPORTED})")
    for key in FISHEYE_KEYS:
        if value(key):
            raise InputError(f"{where}: {key} (a fisheye or rational lens model) is not supported ({SUPPORTED})")
    lists = [k for k in DISTORTION_LISTS if value(k) is not None]
    if lists and any(value(k) is not None for k in DISTORTION_KEYS):
        raise InputError(f"{where}: distortion given twice ({lists[0]} and {', '.join(DISTORTION_KEYS)}): use one")
    if len(lists) > 1:
        raise InputError(f"{where}: distortion given twice ({' and '.join(lists)}): use one")
    if lists:
        coeffs = value(lists[0])
        if not isinstance(coeffs, list) or len(coeffs) not in (4, 5):
            n = len(coeffs) if isinstance(coeffs, list) else None
            raise InputError(f"{where}: {lists[0]} must be a list of 4 or 5 numbers (OpenCV's "
                             f"{', '.join(DISTORTION_KEYS)}), not {n if n is not None else repr(coeffs)}"
                             + (" (a longer OpenCV model is not supported)" if n and n > 5 else ""))
        numbers = [_finite(v, f"{lists[0]}[{i}]", where) for i, v in enumerate(coeffs)] + [0.0] * (5 - len(coeffs))
    else:
        numbers = [_finite(value(k) or 0.0, k, where) for k in DISTORTION_KEYS]
    return tuple(numbers) if any(numbers) else None


def read_frame_camera(path: str | os.PathLike) -> FrameCamera:
    """The intrinsics and distortion of a camera file (module docstring); InputError naming the problem."""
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
    return FrameCamera(intr, read_distortion(doc.get, str(path)))


def read_camera(path: str | os.PathLike) -> Intrinsics:
    """The pinhole intrinsics of a camera file without distortion; InputError for one with it
    (`read_frame_camera` reads both) or any other problem."""
    camera = read_frame_camera(path)
    if camera.distortion is not None:
        raise InputError(f"{path}: the camera has lens distortion ({', '.join(DISTORTION_KEYS)} = "
                         f"{', '.join(f'{v:g}' for v in camera.distortion)}); this reader takes pinhole cameras only")
    return camera.intrinsics


def camera_dict(intr: Intrinsics | FrameCamera) -> dict:
    """A camera file's content (OpenCV spelling) for `intr`: `read_frame_camera` reads it back exactly."""
    distortion = intr.distortion if isinstance(intr, FrameCamera) else None
    intr = intr.intrinsics if isinstance(intr, FrameCamera) else intr
    k = intr.opencv_matrix()
    doc = {"fx": intr.fx, "fy": intr.fy, "cx": float(k[0, 2]), "cy": float(k[1, 2]),
           "width": intr.width, "height": intr.height}
    return {**doc, **dict(zip(DISTORTION_KEYS, distortion))} if distortion else doc
