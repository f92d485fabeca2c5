"""Cameras: pinhole intrinsics in pixels, OpenCV distortion, and resampling an image between cameras.

`Intrinsics` uses the NeRF pixel convention: pixel (i, j) spans [i, i + 1) x [j, j + 1), its
centre at (i + 0.5, j + 0.5); OpenCV and BOP put pixel centres at integers (`opencv_matrix`,
`intrinsics_from_opencv`). A `FrameCamera` adds OpenCV's (k1, k2, p1, p2, k3) distortion, and
`remap_to_camera` resamples an image of one camera into another pinhole camera with the same
centre and orientation (undistorted, anti-aliased).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drwlc.core.errors import InputError


def focal_from_fov(fov_deg: float, width: int) -> float:
    """Focal length in pixels for a horizontal field of view in degrees."""
    return 0.5 * width / math.tan(math.radians(fov_deg) / 2.0)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels for an image of `width` x `height`.

    Pixel (i, j) spans [i, i + 1) x [j, j + 1): its centre is (i + 0.5, j + 0.5), and a
    camera point (X, Y, Z) (OpenCV axes) lands at u = fx X / Z + cx, v = fy Y / Z + cy.
    OpenCV and BOP put pixel centres at integers: their principal point is cx - 0.5,
    cy - 0.5 (`opencv_matrix`).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_fov(cls, size, fov_deg: float) -> "Intrinsics":
        """`size` is an int (square) or (width, height); `fov_deg` is the horizontal field of view."""
        width, height = (size, size) if isinstance(size, int) else (int(size[0]), int(size[1]))
        f = focal_from_fov(fov_deg, width)
        return cls(width, height, f, f, width / 2.0, height / 2.0)

    def matrix(self) -> np.ndarray:
        """K (3, 3) in this project's continuous pixel coordinates."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def opencv_matrix(self) -> np.ndarray:
        """K (3, 3) with OpenCV's / BOP's integer pixel centres."""
        k = self.matrix()
        k[0, 2] -= 0.5
        k[1, 2] -= 0.5
        return k

    def scaled(self, sx: float, sy: float | None = None) -> "Intrinsics":
        """The same camera for the image resized by (sx, sy) (continuous coordinates scale exactly)."""
        sy = sx if sy is None else sy
        return Intrinsics(int(round(self.width * sx)), int(round(self.height * sy)), self.fx * sx, self.fy * sy,
                          self.cx * sx, self.cy * sy)

    def check(self, where: str = "intrinsics") -> None:
        """InputError unless the numbers describe a camera (positive size and focal, finite centre)."""
        for name in ("fx", "fy", "cx", "cy"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"{where}: {name}={v!r} must be a finite number of pixels")
        if self.fx <= 0 or self.fy <= 0:
            raise InputError(f"{where}: fx={self.fx}, fy={self.fy} must be positive")
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError(f"{where}: {name}={v!r} must be a positive integer")

    def check_image(self, width: int, height: int, where: str = "intrinsics") -> None:
        """InputError unless these intrinsics were made for a `width` x `height` image."""
        if (int(width), int(height)) != (self.width, self.height):
            raise InputError(f"{where}: intrinsics are for a {self.width}x{self.height} image, "
                             f"the image is {width}x{height}")


DISTORTION_KEYS = ("k1", "k2", "p1", "p2", "k3")  # OpenCV's order (cv2.undistort's distCoeffs)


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


def _source_map(source: FrameCamera, target: Intrinsics, rotation=None) -> tuple[np.ndarray, np.ndarray]:
    """For each target pixel, the source pixel (OpenCV coordinates) the same ray meets; `rotation`
    (3, 3) takes source camera coordinates to the target's (OpenCV axes), None: the same axes."""
    import cv2

    dist = np.asarray(source.distortion or (0.0,) * len(DISTORTION_KEYS), dtype=np.float64)
    r = None if rotation is None else np.asarray(rotation, dtype=np.float64)
    return cv2.initUndistortRectifyMap(source.intrinsics.opencv_matrix(), dist, r, target.opencv_matrix(),
                                       (target.width, target.height), cv2.CV_32FC1)


def remap_to_camera(image: np.ndarray, source: FrameCamera, target: Intrinsics, border: float = 0.0,
                    rotation=None) -> np.ndarray:
    """`image` (H, W[, C], float32) of the `source` camera as the `target` pinhole camera (same
    centre; the same orientation, or turned by `rotation`, source to target camera axes in
    OpenCV's convention) would see it: undistorted, area-averaged first where the target
    is coarser (no aliasing), bilinear after; what the source does not show is `border`."""
    import cv2

    src = source.intrinsics
    scale_x, scale_y = min(1.0, target.fx / src.fx), min(1.0, target.fy / src.fy)
    if scale_x < 1.0 or scale_y < 1.0:
        size = (max(1, int(round(src.width * scale_x))), max(1, int(round(src.height * scale_y))))
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
        source = FrameCamera(src.scaled(size[0] / src.width, size[1] / src.height), source.distortion)
    map_x, map_y = _source_map(source, target, rotation)
    return cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                     borderValue=(float(border),) * 4)


def reaches_outside(source: FrameCamera, target: Intrinsics, rotation=None) -> bool:
    """True when part of the `target` camera's view (turned by `rotation`, `remap_to_camera`) lies
    outside the `source` image."""
    map_x, map_y = _source_map(source, target, rotation)
    w, h = source.intrinsics.width, source.intrinsics.height
    return bool((map_x < -0.5).any() or (map_x > w - 0.5).any() or (map_y < -0.5).any() or (map_y > h - 0.5).any())


def intrinsics_from_opencv(k, width: int, height: int) -> Intrinsics:
    """Intrinsics of an OpenCV / BOP matrix K (3 x 3 or 9 numbers row by row) for a width x height image."""
    k = np.asarray(k, dtype=np.float64).reshape(3, 3)
    return Intrinsics(int(width), int(height), float(k[0, 0]), float(k[1, 1]), float(k[0, 2]) + 0.5,
                      float(k[1, 2]) + 0.5)
