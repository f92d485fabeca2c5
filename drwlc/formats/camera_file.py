"""Camera files: a JSON object with the image size and the pinhole intrinsics in pixels.

Two spellings, each with its own tools' pixel convention:

* ``fx, fy, cx, cy, width, height``: OpenCV's (``cv2.calibrateCamera``, ROS ``camera_info``,
  BOP's ``camera.json``): the first pixel's centre is (0, 0);
* ``fl_x, fl_y, cx, cy, w, h``: the NeRF tools' (instant-ngp, nerfstudio ``transforms.json``,
  COLMAP): the first pixel's centre is (0.5, 0.5).

Both become a `drwlc.geometry.intrinsics.Intrinsics` (the NeRF convention), so a principal
point is read as the file's tools mean it. Extra keys (distortion, ``camera_angle_x``, frames)
are ignored; a missing key, a value that is not a camera's, or a principal point outside the
image is an `InputError` naming the file.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from drwlc.core.errors import InputError
from drwlc.core.io import read_json
from drwlc.geometry.intrinsics import Intrinsics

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
