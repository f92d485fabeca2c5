"""The pixels refinement compares: a crop around the detection box, at one resolution a level,
and the rays through them for a 6-DoF pose, with their derivatives.

Pixels are in the project's continuous convention (`drwlc.poses.Intrinsics`): pixel (i, j)
spans [i, i + 1) x [j, j + 1), its centre is (i + 0.5, j + 0.5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from drwlc.poses import Intrinsics, skew, so3_exp


@dataclass
class Crop:
    """A grid of (gh, gw) pixels: their centres `u`, `v` (gh, gw) in image pixels and the
    observed colours `image` (gh, gw, 3) in [0, 1] (the image's own pixels, or its area
    means over each cell of a coarser grid)."""

    u: np.ndarray
    v: np.ndarray
    image: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.u.shape

    @property
    def size(self) -> int:
        return int(self.u.size)


def crop_bounds(box, margin: float, width: int, height: int) -> tuple[int, int, int, int] | None:
    """Whole-pixel bounds (x0, y0, x1, y1) of box [x, y, w, h] grown by `margin` x its size on
    each side and clipped to the image; None if nothing of it is in the image."""
    x, y, w, h = (float(v) for v in box)
    if not all(math.isfinite(v) for v in (x, y, w, h)) or w <= 0 or h <= 0:
        return None
    x0, y0 = math.floor(x - margin * w), math.floor(y - margin * h)
    x1, y1 = math.ceil(x + w + margin * w), math.ceil(y + h + margin * h)
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)
    return (x0, y0, x1, y1) if x1 - x0 >= 2 and y1 - y0 >= 2 else None


def crop_level(image: np.ndarray, bounds, grid: int, max_rays: int) -> Crop:
    """The crop `bounds` of a float image (H, W, 3): resampled so that its longer side has
    `grid` cells (area means), or with grid 0 the image's own pixels, every `stride`-th
    (rows and columns) so that at most `max_rays` remain."""
    x0, y0, x1, y1 = bounds
    cw, ch = x1 - x0, y1 - y0
    if grid:
        s = grid / max(cw, ch)
        gw, gh = max(2, round(cw * s)), max(2, round(ch * s))
        pixels = cv2.resize(np.ascontiguousarray(image[y0:y1, x0:x1]), (gw, gh), interpolation=cv2.INTER_AREA)
        u = x0 + (np.arange(gw) + 0.5) * (cw / gw)
        v = y0 + (np.arange(gh) + 0.5) * (ch / gh)
    else:
        stride = max(1, math.ceil(math.sqrt(cw * ch / max_rays)))
        cols, rows = np.arange(x0, x1, stride), np.arange(y0, y1, stride)
        pixels = image[rows][:, cols]
        u, v = cols + 0.5, rows + 0.5
    uu, vv = np.meshgrid(u, v)
    return Crop(u=uu, v=vv, image=np.asarray(pixels, dtype=np.float64))


def object_rays(r: np.ndarray, t: np.ndarray, crop: Crop, intr: Intrinsics):
    """Rays through the crop's pixels for the object-to-camera pose (R, t) (OpenCV camera), in
    the object's frame (the NeRF's): origins o (N, 3), unit directions d (N, 3), and their
    derivatives dO, dD (N, 3, 6) with respect to the pose step xi = (omega, delta) of `step`.

    With x_cam = R x + t, a camera ray d_c is o = -R^T t, d = R^T d_c in the object. After the
    step R' = exp([omega]) R, t' = t + delta: d/d omega of d is R^T [d_c]x, of o is -R^T [t]x,
    and d/d delta of o is -R^T (d does not move with delta).
    """
    dc = np.stack([(crop.u.ravel() - intr.cx) / intr.fx, (crop.v.ravel() - intr.cy) / intr.fy,
                   np.ones(crop.size)], -1)
    dc /= np.linalg.norm(dc, axis=1, keepdims=True)
    rt = r.T
    o = np.broadcast_to(-rt @ t, (crop.size, 3))
    d = dc @ r  # = (R^T d_c) for each row
    d_o = np.zeros((crop.size, 3, 6))
    d_o[:, :, :3] = -rt @ skew(t)
    d_o[:, :, 3:] = -rt
    d_d = np.zeros((crop.size, 3, 6))
    d_d[:, :, :3] = rt[None] @ skew(dc)
    return np.ascontiguousarray(o), d, d_o, d_d


def step(r: np.ndarray, t: np.ndarray, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pose after step xi = (omega (3), delta (3)): R' = exp([omega]) R, t' = t + delta."""
    return so3_exp(xi[:3]) @ r, t + xi[3:]
